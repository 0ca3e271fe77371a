//! `dafc export`.

use super::args::{ExportArgs, PrecisionArg};
use super::list::group;
use crate::export::{export, ExportRequest};
use crate::onnx::Precision;
use anyhow::{anyhow, bail, Context, Result};
use dafc_models::zoo::{Settings, Variant};

pub fn run(a: ExportArgs) -> Result<i32> {
    let variant = Variant::parse(&a.variant).map_err(|e| anyhow!(e))?;
    let mut settings = Settings {
        max_disp: a.max_disp,
        sigma_s: a.sigma_s,
        sigma_r: a.sigma_r,
        kernel_size: a.kernel_size,
        dilation: a.dilation,
        ..Settings::default()
    };
    settings = match (a.dynamic, a.height, a.width) {
        (true, _, _) => settings.dynamic(),
        (false, Some(h), Some(w)) => settings.with_size(h, w),
        (false, None, None) => settings,
        _ => bail!("give both --height and --width (or --dynamic)"),
    };
    // Fail on an unwritable output before the long steps.
    if let Some(dir) = a.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            bail!(
                "cannot write {}: directory {} does not exist",
                a.output.display(),
                dir.display()
            );
        }
    }
    let mut req = ExportRequest::new(variant, settings.clone());
    req.weights = a.weights.clone();
    req.allow_missing = a.allow_missing;
    req.precision = match a.precision {
        PrecisionArg::Fp32 => Precision::Fp32,
        PrecisionArg::Fp16 => Precision::Fp16,
    };
    req.keep_fp32 = a.keep_fp32.as_deref().map(|s| {
        s.split(',')
            .map(str::trim)
            .filter(|k| !k.is_empty() && *k != "none")
            .map(str::to_string)
            .collect()
    });
    if a.keep_fp32.is_some() && req.precision != Precision::Fp16 {
        bail!("--keep-fp32 only applies to --precision fp16");
    }
    req.functions = !a.no_functions;
    req.fold_bn = !a.no_fold_bn;
    if a.weights.is_none() {
        eprintln!("note: no --weights given: using deterministic synthetic weights (the disparity will mean nothing)");
    }
    let t0 = std::time::Instant::now();
    let report = export(&req, &mut |msg| eprintln!("{msg}"))?;
    std::fs::write(&a.output, &report.bytes)
        .with_context(|| format!("cannot write {}", a.output.display()))?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if !report.ignored_keys.is_empty() {
        eprintln!(
            "ignored {} key(s) unused in eval (e.g. {})",
            report.ignored_keys.len(),
            report
                .ignored_keys
                .iter()
                .take(3)
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let size = match (settings.height.known(), settings.width.known()) {
        (Some(h), Some(w)) => format!("{h}x{w}"),
        _ => format!("dynamic (H, W multiples of {})", variant.size_multiple()),
    };
    println!(
        "wrote {} in {:.1} s",
        a.output.display(),
        t0.elapsed().as_secs_f64()
    );
    println!(
        "  variant      {variant} (input {size}, max disparity {})",
        settings.max_disp
    );
    println!("  weights      {}", report.weights_source);
    println!(
        "  nodes        {} ({} BatchNorms folded)",
        report.nodes, report.bn_folded
    );
    println!(
        "  parameters   {} in the reference network, {} stored",
        group(report.reference_params),
        group(report.stored_params)
    );
    println!(
        "  custom ops   {}",
        if report.custom_ops.is_empty() {
            "none".to_string()
        } else {
            report.custom_ops.join(", ")
        }
    );
    if req.precision == Precision::Fp16 {
        let fp16 = report.stored_params - report.fp32_params;
        println!(
            "  precision    fp16 storage, fp32 compute: {} parameters in fp16 ({:.0}%), {} kept fp32{}",
            group(fp16),
            100.0 * fp16 as f64 / report.stored_params.max(1) as f64,
            group(report.fp32_params),
            if report.kept_fp32.is_empty() {
                String::new()
            } else {
                format!(" ({})", report.kept_fp32.join(", "))
            }
        );
    }
    println!("  file size    {:.1} MB", report.bytes.len() as f64 / 1e6);
    Ok(0)
}
