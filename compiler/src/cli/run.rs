//! `dafc run`: a stereo pair to a disparity map, or any model on `.npy` inputs.

use super::args::{RunArgs, RuntimeArg, SessionArgs};
use super::disparity::{self, DispFormat};
use super::image;
use super::stereo_session::{self, StereoSession};
use crate::onnx::read;
use anyhow::{anyhow, bail, Context, Result};
use dafc_formats::npy::{NpyArray, NpyDtype};
use dafc_ops::shape::fmt_shape;
use dafc_runtime::{Backend, NamedTensor, Session, SessionOptions, Threads};
use onnx_protobuf::ModelProto;
use std::path::Path;
use std::time::Instant;

pub fn session_options(a: &SessionArgs) -> SessionOptions {
    backend_options(a.runtime, a.threads, a.no_rewrite)
}

/// [`SessionOptions`] for `runtime` (`check` runs both).
pub fn backend_options(
    runtime: RuntimeArg,
    threads: Option<usize>,
    no_rewrite: bool,
) -> SessionOptions {
    SessionOptions {
        backend: match runtime {
            RuntimeArg::Tract => Backend::Tract,
            RuntimeArg::Ort => Backend::Ort,
        },
        threads: threads.map_or_else(Threads::default, |t| Threads(t.max(1))),
        profile: false,
        rewrite: !no_rewrite,
    }
}

/// Parse `NAME=FILE.npy` arguments and read the arrays (then [`to_inputs`]).
pub fn read_arrays(specs: &[String]) -> Result<Vec<(String, String, NpyArray)>> {
    specs
        .iter()
        .map(|s| {
            let (name, file) = s
                .split_once('=')
                .ok_or_else(|| anyhow!("--input {s:?}: expected NAME=FILE.npy"))?;
            let a = dafc_formats::npy::read(file).with_context(|| format!("--input {name}"))?;
            Ok((name.to_string(), file.to_string(), a))
        })
        .collect()
}

/// The arrays as inputs of `model`. Every array must be float32, the one element type dafc
/// feeds; an input the model declares with another element type is refused too.
pub fn to_inputs(
    arrays: Vec<(String, String, NpyArray)>,
    model: &ModelProto,
) -> Result<Vec<NamedTensor>> {
    let declared = read::input_types(model);
    arrays
        .into_iter()
        .map(|(name, file, a)| {
            if let Some(t) = declared
                .get(&name)
                .copied()
                .flatten()
                .filter(|&t| t != read::ELEM_FLOAT)
            {
                bail!(
                    "--input {name}: the model's input {name} has element type {}; dafc feeds float32 inputs only",
                    read::elem_type_name(t)
                );
            }
            if a.dtype != NpyDtype::F32 {
                bail!(
                    "--input {name}: {file} holds {} values, the model's input {name} takes float32 (convert it, e.g. numpy's .astype(np.float32))",
                    npy_type_name(a.dtype)
                );
            }
            let data = a.to_f32(&file)?;
            Ok((name, a.shape, data))
        })
        .collect()
}

/// [`read_arrays`], then [`to_inputs`].
pub fn read_inputs(specs: &[String], model: &ModelProto) -> Result<Vec<NamedTensor>> {
    to_inputs(read_arrays(specs)?, model)
}

fn npy_type_name(t: NpyDtype) -> &'static str {
    match t {
        NpyDtype::F16 => "float16 (<f2)",
        NpyDtype::F32 => "float32 (<f4)",
        NpyDtype::F64 => "float64 (<f8)",
        NpyDtype::I32 => "int32 (<i4)",
        NpyDtype::I64 => "int64 (<i8)",
    }
}

/// A dynamic dafc model records its size rule (`dafc.size_multiple`, `dafc.min_size`); inputs
/// of rank 4 whose H and W the model leaves symbolic must keep it, or the backbone fails
/// somewhere inside with a message about an inner node. Refused here naming the input, the
/// declared and the given shape.
pub fn check_size_rule(model: &ModelProto, label: &str, inputs: &[NamedTensor]) -> Result<()> {
    let (m, min) = size_rule(model);
    if m <= 1 && min <= 1 {
        return Ok(());
    }
    let variant = read::metadata(model, "dafc.variant").unwrap_or("this model");
    for (name, shape, _) in inputs {
        let Some(dims) = read::input_dims(model, name) else {
            continue;
        };
        if dims.len() != 4 || shape.len() != 4 {
            continue;
        }
        let free = |k: usize| dims[k].parse::<usize>().is_err();
        let bad = |k: usize| free(k) && (shape[k] % m != 0 || shape[k] < min);
        if bad(2) || bad(3) {
            bail!(
                "model {label}: input {name} has shape {}, expected [{}] with H and W multiples of {m}, at least {min} (the size rule of {variant})",
                fmt_shape(shape),
                dims.join(",")
            );
        }
    }
    Ok(())
}

pub fn run(a: RunArgs) -> Result<i32> {
    let opts = session_options(&a.session);
    match (&a.left, &a.right) {
        (Some(l), Some(r)) => run_stereo(&a, l, r, opts),
        _ if !a.inputs.is_empty() => run_generic(&a, opts),
        _ => bail!("give --left and --right (stereo), or --input NAME=FILE.npy (any model)"),
    }
}

fn run_generic(a: &RunArgs, opts: SessionOptions) -> Result<i32> {
    let dir = a
        .output_dir
        .clone()
        .ok_or_else(|| anyhow!("generic mode needs --output-dir DIR"))?;
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let label = a.model.display().to_string();
    let arrays = read_arrays(&a.inputs)?;
    let bytes = read::read_bytes(&a.model)?;
    let model = read::parse(&bytes, &label)?;
    let inputs = to_inputs(arrays, &model)?;
    check_size_rule(&model, &label, &inputs)?;
    let t0 = Instant::now();
    let mut s = Session::from_bytes(&bytes, &label, opts)?;
    let t_load = t0.elapsed();
    let t1 = Instant::now();
    let outs = s.run(inputs)?;
    let t_run = t1.elapsed();
    for (name, shape, data) in &outs {
        let path = dir.join(format!("{}.npy", sanitize(name)));
        dafc_formats::npy::write_f32(&path, shape, data)?;
        println!("wrote {} {:?}", path.display(), shape);
    }
    println!(
        "load {:.3} s, run {:.3} s ({:?})",
        t_load.as_secs_f64(),
        t_run.as_secs_f64(),
        s.backend()
    );
    Ok(0)
}

fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The size rule a dafc model records (`dafc.size_multiple`, `dafc.min_size`), if any.
pub fn size_rule(m: &ModelProto) -> (usize, usize) {
    let get = |k: &str| read::metadata(m, k).and_then(|v| v.parse::<usize>().ok());
    (
        get("dafc.size_multiple").unwrap_or(1).max(1),
        get("dafc.min_size").unwrap_or(1),
    )
}

fn run_stereo(a: &RunArgs, left: &Path, right: &Path, opts: SessionOptions) -> Result<i32> {
    let t0 = Instant::now();
    let bytes = read::read_bytes(&a.model)?;
    let (l, r) = stereo_session::read_pair(left, right)?;
    // the output format and the ground truth are checked before the model runs: bad
    // arguments fail fast
    let output = match &a.output {
        Some(out) => Some((out, DispFormat::of(out, "--output")?)),
        None => None,
    };
    let gt = match &a.gt {
        Some(g) => Some(disparity::read_ground_truth_for(
            g, left, l.height, l.width,
        )?),
        None => None,
    };
    let mut s = StereoSession::load(&a.model, &bytes, opts)?;
    let t_prep = t0.elapsed();
    let d = s.infer(&l, &r)?;
    let (h, w) = d.input;
    if let Some((out, format)) = output {
        format.write(out, d.height, d.width, &d.values)?;
        println!("wrote {}", out.display());
    }
    if let Some(c) = &a.color {
        image::write_color(c, d.height, d.width, &d.values)?;
        println!("wrote {}", c.display());
    }
    let finite: Vec<f32> = d.values.iter().copied().filter(|v| v.is_finite()).collect();
    let mean = finite.iter().map(|&v| v as f64).sum::<f64>() / finite.len().max(1) as f64;
    let max = finite.iter().copied().fold(f32::MIN, f32::max);
    println!(
        "disparity {}x{} (model input {h}x{w}): mean {mean:.2} px, max {max:.2} px",
        d.height, d.width
    );
    if let (Some(g), Some(gt)) = (&a.gt, &gt) {
        let e = disparity::errors(&d.values, gt);
        println!("vs ground truth {} {}", g.display(), e.summary());
    }
    println!(
        "timings: load+prepare {:.3} s, inference {:.3} s ({:?})",
        t_prep.as_secs_f64(),
        d.seconds,
        s.backend()
    );
    Ok(0)
}
