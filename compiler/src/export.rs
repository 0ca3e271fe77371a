//! The export pipeline: build the variant's graph, bind weights, run the passes, lower to ONNX.

use crate::onnx::{emit, EmitOptions, Precision};
use crate::passes;
use crate::weights::{self, BindOptions, Weights};
use anyhow::{Context, Result};
use dafc_models::zoo::{build, Settings, Variant};
use protobuf::Message;
use std::path::PathBuf;

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportRequest {
    pub variant: Variant,
    pub settings: Settings,
    /// A checkpoint (`.pth`/`.tar`/`.pt`, zip or legacy) or `.safetensors`; `None` = synthetic.
    pub weights: Option<PathBuf>,
    pub allow_missing: bool,
    pub precision: Precision,
    pub functions: bool,
    pub fold_bn: bool,
    /// With fp16: module prefixes kept in float32; `None` = the variant's default
    /// ([`Variant::fp16_keep_fp32`]).
    pub keep_fp32: Option<Vec<String>>,
}

impl ExportRequest {
    pub fn new(variant: Variant, settings: Settings) -> Self {
        ExportRequest {
            variant,
            settings,
            weights: None,
            allow_missing: false,
            precision: Precision::Fp32,
            functions: true,
            fold_bn: true,
            keep_fp32: None,
        }
    }
}

/// What an export produced, for the summary a user sees.
#[derive(Debug, Clone)]
pub struct ExportReport {
    pub bytes: Vec<u8>,
    pub nodes: usize,
    /// Scalars stored in the model's initializers.
    pub stored_params: usize,
    /// Of those, stored as float32 (all of them unless fp16).
    pub fp32_params: usize,
    /// With fp16: the module prefixes kept in float32.
    pub kept_fp32: Vec<String>,
    /// Learnable parameters of the reference network (its `parameters()` count).
    pub reference_params: usize,
    pub custom_ops: Vec<String>,
    pub bn_folded: usize,
    pub ignored_keys: Vec<String>,
    pub weights_source: String,
    pub warnings: Vec<String>,
}

/// Run the pipeline; `progress` receives one line per long step.
pub fn export(req: &ExportRequest, progress: &mut dyn FnMut(&str)) -> Result<ExportReport> {
    progress(&format!("building {} ...", req.variant));
    let mut graph = build(req.variant, &req.settings).map_err(|e| anyhow::anyhow!("{e}"))?;
    let reference_params = graph.learnable_count();
    let mut w: Weights = match &req.weights {
        None => weights::synthetic(&graph, 20201015),
        Some(path) => {
            progress(&format!("reading weights {} ...", path.display()));
            let mut sd = dafc_formats::state_dict::load(path)
                .with_context(|| format!("cannot read weights {}", path.display()))?;
            sd.strip_data_parallel_prefix();
            weights::bind(
                &graph,
                &sd,
                &path.display().to_string(),
                BindOptions {
                    allow_missing: req.allow_missing,
                },
            )?
        }
    };
    let bn_folded = if req.fold_bn {
        passes::bn_fold::run(&mut graph, &mut w)
    } else {
        0
    };
    passes::prune::run(&mut graph);
    progress("lowering to ONNX ...");
    let keep_fp32: Vec<String> = match (&req.keep_fp32, req.precision) {
        (_, Precision::Fp32) => vec![],
        (Some(k), _) => k.clone(),
        (None, _) => req
            .variant
            .fp16_keep_fp32()
            .iter()
            .map(|s| s.to_string())
            .collect(),
    };
    let mut metadata = vec![("dafc.bn_folded".to_string(), bn_folded.to_string())];
    metadata.push((
        "dafc.reference_params".to_string(),
        reference_params.to_string(),
    ));
    let e = emit(
        &graph,
        &w,
        &EmitOptions {
            precision: req.precision,
            functions: req.functions,
            metadata,
            keep_fp32: keep_fp32.clone(),
        },
    )?;
    let stored = || graph.params.iter().filter(|p| p.value.is_some());
    let stored_params = stored().map(|p| p.shape.iter().product::<usize>()).sum();
    let fp32_params = stored()
        .filter(|p| {
            req.precision == Precision::Fp32
                || keep_fp32.iter().any(|k| p.name.starts_with(k.as_str()))
        })
        .map(|p| p.shape.iter().product::<usize>())
        .sum();
    let bytes = e
        .model
        .write_to_bytes()
        .context("serialising the ONNX model")?;
    Ok(ExportReport {
        nodes: e.model.graph.node.len(),
        bytes,
        stored_params,
        fp32_params,
        kept_fp32: keep_fp32,
        reference_params,
        custom_ops: e.custom_ops,
        bn_folded,
        ignored_keys: w.ignored,
        weights_source: w.source,
        warnings: e.warnings,
    })
}
