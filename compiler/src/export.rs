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
        },
    )?;
    let stored_params = graph
        .params
        .iter()
        .filter(|p| p.value.is_some())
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
        reference_params,
        custom_ops: e.custom_ops,
        bn_folded,
        ignored_keys: w.ignored,
        weights_source: w.source,
        warnings: e.warnings,
    })
}
