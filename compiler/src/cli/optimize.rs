//! `dafc optimize`: write a model with dafc's load-time rewrites applied, for onnxruntime hosts
//! that load `libdafc_ort.so` (Python, C++): they then get the Winograd and polyphase
//! convolutions that `dafc run` and the Rust `Session` apply by themselves at load.

use super::args::OptimizeArgs;
use crate::onnx::read;
use anyhow::{Context, Result};

pub fn run(a: OptimizeArgs) -> Result<i32> {
    let label = a.model.display().to_string();
    let bytes = std::fs::read(&a.model).with_context(|| format!("model {label}: cannot read"))?;
    // The same checks as `dafc run`: a malformed file is refused here with its problem named.
    read::parse(&bytes, &label)?;
    let (rewritten, report) = dafc_runtime::rewrite::rewrite_bytes(&label, &bytes)?;
    let out = rewritten.as_deref().unwrap_or(&bytes);
    std::fs::write(&a.output, out)
        .with_context(|| format!("cannot write {}", a.output.display()))?;
    println!(
        "{}: {} 3×3×3 convolution(s) → {}, {} 3×3 convolution(s) → {}, {} transposed convolution(s) → {} in domain {} ({} with the Relu fused, {} reading the Concat before them in place as {} / {})",
        a.output.display(),
        report.winograd_convs,
        dafc_runtime::rewrite::WINOGRAD_CONV3D,
        report.winograd_convs_2d,
        dafc_runtime::rewrite::WINOGRAD_CONV2D,
        report.conv_transposes,
        dafc_runtime::rewrite::CONV_TRANSPOSE3D,
        dafc_runtime::rewrite::RUNTIME_DOMAIN,
        report.fused_relus,
        report.fused_concats,
        dafc_runtime::rewrite::CONCAT_WINOGRAD_CONV3D,
        dafc_runtime::rewrite::CONCAT_WINOGRAD_CONV2D,
    );
    if report.nodes() > 0 {
        println!(
            "  runs on dafc (run, bench, the Rust Session) and on onnxruntime with \
             libdafc_ort.so registered; stock onnxruntime without the library cannot run it"
        );
    } else {
        println!("  nothing to rewrite: the file is a copy of the input");
    }
    Ok(0)
}
