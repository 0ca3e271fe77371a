//! [`Session`]: load a `.onnx` model on a chosen runtime (tract or onnxruntime) with the dafc
//! kernels registered, and run it with named f32 inputs.
//!
//! ```no_run
//! use dafc_runtime::{Backend, Session, SessionOptions};
//! let mut s = Session::load("model.onnx", SessionOptions { backend: Backend::Tract, ..Default::default() })?;
//! let out = s.run(vec![("left".into(), vec![1, 3, 96, 192], vec![0.0; 3 * 96 * 192]),
//!                      ("right".into(), vec![1, 3, 96, 192], vec![0.0; 3 * 96 * 192])])?;
//! println!("{} {:?}", out[0].0, out[0].1);
//! # anyhow::Ok(())
//! ```

use crate::kernels::Threads;
use crate::profile::Profile;
use crate::rewrite::RewriteReport;
use crate::tract::session::TractBackend;
use anyhow::{anyhow, bail, Context, Result};
use dafc_ops::shape::fmt_shape;
use dafc_ops::Dim;
use std::collections::HashMap;
use std::path::Path;
use tract_onnx::prelude::tract_ndarray::{ArrayD, IxDyn};

/// A named f32 tensor: name, shape, row-major data.
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// A model input or output: its name and its declared shape (`None` if the rank is unknown;
/// symbolic dims as [`Dim::Symbol`]).
#[derive(Debug, Clone, PartialEq)]
pub struct IoInfo {
    pub name: String,
    pub shape: Option<Vec<Dim>>,
}

/// Which runtime executes the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// tract (pure Rust; the default).
    #[default]
    Tract,
    /// onnxruntime, loaded from `ORT_DYLIB_PATH` or `.venv/ort_dylib_path` (feature `ort`).
    Ort,
    /// onnxruntime without dafc's kernels: custom nodes run their model-local function bodies.
    OrtFunctionBodies,
}

/// How to load a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionOptions {
    pub backend: Backend,
    /// Threads for our kernels (and onnxruntime's intra-op pool).
    pub threads: Threads,
    /// Prepare [`Session::run_profiled`] (onnxruntime must turn its profiler on at load; tract
    /// needs nothing).
    pub profile: bool,
    /// Apply dafc's load-time rewrites ([`crate::rewrite`]: 3×3×3 convolutions on the Winograd
    /// kernel, 3-D transposed convolutions on the polyphase kernel; on by default). Ignored for
    /// [`Backend::OrtFunctionBodies`], which runs stock onnxruntime.
    pub rewrite: bool,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions {
            backend: Backend::default(),
            threads: Threads::default(),
            profile: false,
            rewrite: true,
        }
    }
}

enum Inner {
    Tract(TractBackend),
    #[cfg(feature = "ort")]
    Ort(crate::ort::session::OrtBackend),
}

/// A loaded model, ready to run.
pub struct Session {
    label: String,
    backend: Backend,
    inner: Inner,
}

impl Session {
    /// Load the model at `path`.
    pub fn load(path: impl AsRef<Path>, options: SessionOptions) -> Result<Session> {
        let path = path.as_ref();
        let bytes = std::fs::read(path)
            .with_context(|| format!("model {}: cannot read", path.display()))?;
        Session::from_bytes(&bytes, &path.display().to_string(), options)
    }

    /// Load a model from memory; `label` names it in errors (a file name, say).
    pub fn from_bytes(bytes: &[u8], label: &str, options: SessionOptions) -> Result<Session> {
        let inner = match options.backend {
            Backend::Tract => Inner::Tract(TractBackend::new(
                label,
                bytes,
                options.threads,
                options.rewrite,
            )?),
            #[cfg(feature = "ort")]
            Backend::Ort | Backend::OrtFunctionBodies => {
                Inner::Ort(crate::ort::session::OrtBackend::new(
                    label,
                    bytes,
                    options.threads,
                    options.backend == Backend::Ort,
                    options.profile,
                    options.rewrite && options.backend == Backend::Ort,
                )?)
            }
            #[cfg(not(feature = "ort"))]
            Backend::Ort | Backend::OrtFunctionBodies => {
                bail!("model {label}: dafc-runtime was built without the `ort` feature")
            }
        };
        Ok(Session {
            label: label.to_string(),
            backend: options.backend,
            inner,
        })
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// What dafc's load-time rewrites changed in the model ([`crate::rewrite`]).
    pub fn rewrites(&self) -> RewriteReport {
        match &self.inner {
            Inner::Tract(b) => b.rewrites,
            #[cfg(feature = "ort")]
            Inner::Ort(b) => b.rewrites,
        }
    }

    /// The model's inputs, in graph order.
    pub fn inputs(&self) -> &[IoInfo] {
        match &self.inner {
            Inner::Tract(b) => &b.inputs,
            #[cfg(feature = "ort")]
            Inner::Ort(b) => &b.inputs,
        }
    }

    /// The model's outputs, in graph order.
    pub fn outputs(&self) -> &[IoInfo] {
        match &self.inner {
            Inner::Tract(b) => &b.outputs,
            #[cfg(feature = "ort")]
            Inner::Ort(b) => &b.outputs,
        }
    }

    /// Run with every input given by name (any order); returns the outputs in graph order.
    pub fn run(&mut self, inputs: Vec<NamedTensor>) -> Result<Vec<NamedTensor>> {
        let ordered = self.check_inputs(inputs)?;
        match &mut self.inner {
            Inner::Tract(b) => b.run(ordered),
            #[cfg(feature = "ort")]
            Inner::Ort(b) => b.run(ordered),
        }
    }

    /// [`Session::run`], and where the time went by op type. On onnxruntime the session must be
    /// loaded with [`SessionOptions::profile`], and is profiled once.
    pub fn run_profiled(
        &mut self,
        inputs: Vec<NamedTensor>,
    ) -> Result<(Vec<NamedTensor>, Profile)> {
        let ordered = self.check_inputs(inputs)?;
        match &mut self.inner {
            Inner::Tract(b) => b.run_profiled(ordered),
            #[cfg(feature = "ort")]
            Inner::Ort(b) => b.run_profiled(ordered),
        }
    }

    /// [`Session::run`] with ndarray arrays (tract's and ort's ndarray, re-exported as
    /// [`crate::ndarray`]).
    pub fn run_arrays(
        &mut self,
        inputs: Vec<(String, ArrayD<f32>)>,
    ) -> Result<Vec<(String, ArrayD<f32>)>> {
        let inputs = inputs
            .into_iter()
            .map(|(name, a)| {
                let shape = a.shape().to_vec();
                // Standard layout first, so the flat data is row-major.
                let data = a.as_standard_layout().iter().copied().collect();
                (name, shape, data)
            })
            .collect();
        self.run(inputs)?
            .into_iter()
            .map(|(name, shape, data)| {
                let a = ArrayD::from_shape_vec(IxDyn(&shape), data)
                    .map_err(|e| anyhow!("model {}: output {name}: {e}", self.label))?;
                Ok((name, a))
            })
            .collect()
    }

    /// Names, sizes and shapes against the model's declaration; symbols must agree across inputs.
    fn check_inputs(&self, inputs: Vec<NamedTensor>) -> Result<Vec<NamedTensor>> {
        let label = &self.label;
        let mut by_name: HashMap<String, NamedTensor> = HashMap::new();
        for t in inputs {
            let n = t.1.iter().product::<usize>();
            if n != t.2.len() {
                bail!(
                    "model {label}: input {} has shape {} ({n} values) but {} values were given",
                    t.0,
                    fmt_shape(&t.1),
                    t.2.len()
                );
            }
            if !self.inputs().iter().any(|i| i.name == t.0) {
                let names: Vec<&str> = self.inputs().iter().map(|i| i.name.as_str()).collect();
                bail!(
                    "model {label}: has no input {} (inputs: {})",
                    t.0,
                    names.join(", ")
                );
            }
            if by_name.insert(t.0.clone(), t).is_some() {
                bail!("model {label}: an input is given twice");
            }
        }
        let mut symbols: HashMap<String, (usize, String)> = HashMap::new();
        let mut ordered = Vec::with_capacity(by_name.len());
        for info in self.inputs() {
            let t = by_name
                .remove(&info.name)
                .ok_or_else(|| anyhow!("model {label}: input {} is missing", info.name))?;
            if let Some(expected) = &info.shape {
                let mismatch = || {
                    anyhow!(
                        "model {label}: input {} has shape {}, expected {}",
                        info.name,
                        fmt_shape(&t.1),
                        fmt_shape(expected)
                    )
                };
                if expected.len() != t.1.len() {
                    return Err(mismatch());
                }
                for (e, &a) in expected.iter().zip(&t.1) {
                    match e {
                        Dim::Known(k) if *k != a => return Err(mismatch()),
                        // A plain symbol (H) must take one value across all inputs; expressions
                        // and unknown dims are left to the runtime.
                        Dim::Symbol(s) if is_plain_symbol(s) => match symbols.get(s) {
                            Some((v, from)) if *v != a => bail!(
                                "model {label}: input {} has shape {}, expected {}: {s} = {a} here but {s} = {v} in input {from}",
                                info.name,
                                fmt_shape(&t.1),
                                fmt_shape(expected)
                            ),
                            Some(_) => {}
                            None => {
                                symbols.insert(s.clone(), (a, info.name.clone()));
                            }
                        },
                        _ => {}
                    }
                }
            }
            ordered.push(t);
        }
        Ok(ordered)
    }
}

fn is_plain_symbol(s: &str) -> bool {
    s != "?" && !s.is_empty() && s.chars().all(|c| c.is_alphanumeric() || c == '_')
}
