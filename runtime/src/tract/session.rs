//! The tract backend of [`crate::Session`].
//!
//! A model with concrete input shapes is optimized once at load. A model whose inputs have
//! symbolic dims gets a plan per set of concrete input shapes, built at the first run with those
//! shapes by fixing the input facts from the actual inputs.

use super::guard::{catch_tract, read_model_rewritten};
use super::set_threads;
use crate::kernels::Threads;
use crate::profile::{Profile, Totals};
use crate::rewrite::RewriteReport;
use crate::session::{IoInfo, NamedTensor};
use anyhow::{anyhow, Context, Result};
use dafc_ops::{Dim, DimLike};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;
use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::GenericFactoid;

type Plan = Arc<TypedRunnableModel>;

/// A pool of `threads` for tract's matrix products; single-threaded if one thread is asked for
/// or the pool cannot be built (never a panic).
fn executor(threads: Threads) -> Executor {
    if threads.0 <= 1 {
        return Executor::SingleThread;
    }
    rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("dafc-tract-{i}"))
        .num_threads(threads.0)
        .build()
        .map_or(Executor::SingleThread, |p| {
            Executor::MultiThread(Arc::new(p))
        })
}

pub struct TractBackend {
    label: String,
    /// tract's own thread pool for its matrix products (convolutions), sized like our kernels'.
    executor: Executor,
    model: InferenceModel,
    threads: Threads,
    /// The plan of a model with concrete input shapes.
    general: Option<Plan>,
    /// Plans specialised to concrete input shapes, for a model with symbolic inputs.
    by_shape: HashMap<Vec<Vec<usize>>, Plan>,
    pub inputs: Vec<IoInfo>,
    pub outputs: Vec<IoInfo>,
    /// What the load-time rewrites changed.
    pub rewrites: RewriteReport,
}

fn dims_of(fact: &InferenceFact) -> Option<Vec<Dim>> {
    if fact.shape.is_open() {
        return None;
    }
    Some(
        fact.shape
            .dims()
            .map(|d| match d {
                GenericFactoid::Only(t) => match t.as_i64() {
                    Some(v) if v >= 0 => Dim::Known(v as usize),
                    _ => Dim::Symbol(t.to_string()),
                },
                GenericFactoid::Any => Dim::Symbol("?".into()),
            })
            .collect(),
    )
}

fn optimize(model: InferenceModel, threads: Threads) -> TractResult<Plan> {
    let mut typed = model.into_optimized()?;
    set_threads(&mut typed, threads);
    typed.into_runnable()
}

impl TractBackend {
    pub fn new(label: &str, bytes: &[u8], threads: Threads, rewrite: bool) -> Result<Self> {
        let (model, rewrites) = read_model_rewritten(label, bytes, rewrite)?;
        let io = |outlets: &[OutletId]| -> Result<Vec<IoInfo>> {
            outlets
                .iter()
                .map(|&o| {
                    let name = model
                        .outlet_label(o)
                        .map(str::to_string)
                        .unwrap_or_else(|| model.node(o.node).name.clone());
                    Ok(IoInfo {
                        name,
                        shape: dims_of(model.outlet_fact(o)?),
                    })
                })
                .collect()
        };
        let inputs = io(model.input_outlets()?)?;
        let outputs = io(model.output_outlets()?)?;
        let concrete = inputs.iter().all(|i| {
            i.shape
                .as_ref()
                .is_some_and(|s| s.iter().all(|d| d.as_known().is_some()))
        });
        // A symbolic model gets a plan per concrete input shape, built at the first run with
        // that shape: tract 0.23 optimizes symbolic plans that can fail at run time
        // ("Undetermined symbol in expression: N" in a Resize whose sizes come from Shape), and
        // concrete plans are also the faster ones.
        let general = if concrete {
            Some(catch_tract(label, "optimizing it", || {
                optimize(model.clone(), threads).map_err(|e| anyhow!("model {label}: {e:#}"))
            })?)
        } else {
            None
        };
        Ok(TractBackend {
            executor: executor(threads),
            label: label.to_string(),
            model,
            threads,
            general,
            by_shape: HashMap::new(),
            inputs,
            outputs,
            rewrites,
        })
    }

    fn plan_for(&mut self, shapes: Vec<Vec<usize>>) -> Result<Plan> {
        if let Some(p) = &self.general {
            return Ok(p.clone());
        }
        if let Some(p) = self.by_shape.get(&shapes) {
            return Ok(p.clone());
        }
        let mut m = self.model.clone();
        for (i, s) in shapes.iter().enumerate() {
            m.set_input_fact(
                i,
                InferenceFact::dt_shape(
                    f32::datum_type(),
                    s.iter().map(|&d| d.to_dim()).collect::<TVec<_>>(),
                ),
            )?;
        }
        let what = format!("optimizing it for input shapes {shapes:?}");
        let plan = catch_tract(&self.label, &what, || {
            optimize(m, self.threads)
                .map_err(|e| anyhow!("model {}: with input shapes {shapes:?}: {e:#}", self.label))
        })?;
        self.by_shape.insert(shapes, plan.clone());
        Ok(plan)
    }

    /// Run with inputs already ordered and checked against [`Self::inputs`].
    pub fn run(&mut self, inputs: Vec<NamedTensor>) -> Result<Vec<NamedTensor>> {
        let (plan, values) = self.prepare(inputs)?;
        let outs = multithread_tract_scope(self.executor.clone(), || plan.run(values))
            .map_err(|e| anyhow!("model {}: {e:#}", self.label))?;
        self.named_outputs(&outs)
    }

    /// [`Self::run`], timing every node of the plan.
    pub fn run_profiled(
        &mut self,
        inputs: Vec<NamedTensor>,
    ) -> Result<(Vec<NamedTensor>, Profile)> {
        let (plan, values) = self.prepare(inputs)?;
        let mut totals = Totals::default();
        let outs = multithread_tract_scope(self.executor.clone(), || {
            let mut state = TypedSimpleState::new(&plan)?;
            state.run_plan_with_eval(values, |ctx, st, node, input| {
                let t = Instant::now();
                let r = tract_onnx::tract_core::plan::eval(ctx, st, node, input);
                totals.add(&node.op().name(), t.elapsed());
                r
            })
        })
        .map_err(|e| anyhow!("model {}: {e:#}", self.label))?;
        Ok((self.named_outputs(&outs)?, totals.into_profile()))
    }

    fn prepare(&mut self, inputs: Vec<NamedTensor>) -> Result<(Plan, TVec<TValue>)> {
        let shapes: Vec<Vec<usize>> = inputs.iter().map(|t| t.1.clone()).collect();
        let plan = self.plan_for(shapes)?;
        let mut values = TVec::new();
        for (name, shape, data) in inputs {
            // Moves the data (stereo inputs are large); the session checked the size already.
            let a = tract_ndarray::ArrayD::from_shape_vec(shape, data)
                .with_context(|| format!("model {}: input {name}", self.label))?;
            values.push(a.into_tensor().into_tvalue());
        }
        Ok((plan, values))
    }

    fn named_outputs(&self, outs: &[TValue]) -> Result<Vec<NamedTensor>> {
        outs.iter()
            .zip(&self.outputs)
            .map(|(t, info)| {
                let data = t.try_as_plain_ram()?.as_slice::<f32>()?.to_vec();
                Ok((info.name.clone(), t.shape().to_vec(), data))
            })
            .collect::<TractResult<Vec<_>>>()
            .map_err(|e| anyhow!("model {}: reading outputs: {e}", self.label))
    }
}
