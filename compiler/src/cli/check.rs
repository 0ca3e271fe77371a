//! `dafc check`: the same model on tract, on onnxruntime with dafc's kernels, and on onnxruntime
//! with the function bodies alone; pairwise and against `--expect`.

use super::args::{CheckArgs, RuntimeArg};
use super::run::{backend_options, check_size_rule, read_inputs};
use super::synthetic::fixed_shape_inputs;
use anyhow::{bail, Context, Result};
use dafc_runtime::{NamedTensor, Session};

struct Outcome {
    label: &'static str,
    result: Result<Vec<f32>>,
}

fn diff(a: &[f32], b: &[f32]) -> Option<(f32, f64)> {
    (a.len() == b.len()).then(|| {
        let mut max = 0.0f32;
        let mut sum = 0.0f64;
        for (x, y) in a.iter().zip(b) {
            let d = (x - y).abs();
            max = max.max(d);
            sum += d as f64;
        }
        (max, sum / a.len().max(1) as f64)
    })
}

pub fn run(a: CheckArgs) -> Result<i32> {
    let label = a.model.display().to_string();
    let bytes = crate::onnx::read::read_bytes(&a.model)?;
    let model = crate::onnx::read::parse(&bytes, &label)?;
    let tract = Session::from_bytes(
        &bytes,
        &label,
        backend_options(RuntimeArg::Tract, a.threads, a.no_rewrite),
    )?;
    let inputs = if a.inputs.is_empty() {
        fixed_shape_inputs(&tract, "give --input NAME=FILE.npy")?
    } else {
        read_inputs(&a.inputs, &model)?
    };
    check_size_rule(&model, &a.model.display().to_string(), &inputs)?;
    // Read before running anything: a bad file fails at once.
    let expect = a.expect.as_deref().map(read_expected).transpose()?;
    let mut outcomes = vec![Outcome {
        label: "tract+dafc",
        result: first(tract, inputs.clone()),
    }];
    outcomes.push(Outcome {
        label: "onnxruntime+dafc",
        result: Session::from_bytes(
            &bytes,
            &label,
            backend_options(RuntimeArg::Ort, a.threads, a.no_rewrite),
        )
        .and_then(|s| first(s, inputs.clone())),
    });
    outcomes.push(Outcome {
        label: "onnxruntime (function bodies)",
        result: run_bodies_only((&bytes, &label), &model, inputs.clone()),
    });

    let mut failed = false;
    for o in &outcomes {
        if let Err(e) = &o.result {
            println!("{:32} FAILED: {e:#}", o.label);
            failed = true;
        }
    }
    let ok: Vec<(&str, &Vec<f32>)> = outcomes
        .iter()
        .filter_map(|o| o.result.as_ref().ok().map(|v| (o.label, v)))
        .collect();
    for i in 0..ok.len() {
        for j in i + 1..ok.len() {
            report(ok[i].0, ok[j].0, ok[i].1, ok[j].1, a.tolerance, &mut failed);
        }
        if let Some(e) = &expect {
            report(ok[i].0, "expected", ok[i].1, e, a.tolerance, &mut failed);
        }
    }
    println!(
        "{}",
        if failed {
            "check FAILED"
        } else {
            "check passed"
        }
    );
    Ok(if failed { 1 } else { 0 })
}

/// The expected output: a `.npy` array, or a `.pfm` image (a disparity map, rows top first).
fn read_expected(p: &std::path::Path) -> Result<Vec<f32>> {
    let what = || format!("--expect {}", p.display());
    if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("pfm")) {
        Ok(dafc_formats::pfm::read(p).with_context(what)?.data)
    } else {
        Ok(dafc_formats::npy::read_f32(p).with_context(what)?.1)
    }
}

fn report(a: &str, b: &str, x: &[f32], y: &[f32], tol: f32, failed: &mut bool) {
    match diff(x, y) {
        Some((max, mean)) => {
            let ok = max <= tol;
            *failed |= !ok;
            println!(
                "{a:>30} vs {b:<30} max abs {max:.3e}  mean abs {mean:.3e}  {}",
                if ok { "ok" } else { "ABOVE TOLERANCE" }
            );
        }
        None => {
            *failed = true;
            println!(
                "{a:>30} vs {b:<30} different sizes ({} vs {})",
                x.len(),
                y.len()
            );
        }
    }
}

fn first(mut s: Session, inputs: Vec<NamedTensor>) -> Result<Vec<f32>> {
    let outs = s.run(inputs)?;
    outs.into_iter()
        .next()
        .map(|o| o.2)
        .context("the model has no output")
}

/// onnxruntime without dafc's kernels: only possible if the model carries function bodies.
fn run_bodies_only(
    (bytes, label): (&[u8], &str),
    m: &onnx_protobuf::ModelProto,
    inputs: Vec<NamedTensor>,
) -> Result<Vec<f32>> {
    let uses_custom = m.graph.node.iter().any(|n| n.domain == dafc_ops::DOMAIN);
    if uses_custom && m.functions.is_empty() {
        bail!("the model has no function bodies (exported with --no-functions)");
    }
    let opts = dafc_runtime::SessionOptions {
        backend: dafc_runtime::Backend::OrtFunctionBodies,
        ..Default::default()
    };
    first(Session::from_bytes(bytes, label, opts)?, inputs)
}
