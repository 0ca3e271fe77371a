//! The onnxruntime backend of [`crate::Session`]: our operators registered with
//! `with_operators`, the library loaded through [`super::environment`].

use super::{environment, operator_domain, runtime_domain};
use crate::kernels::Threads;
use crate::profile::{parse_ort_trace, Profile};
use crate::rewrite::RewriteReport;
use crate::session::{IoInfo, NamedTensor};
use anyhow::{anyhow, bail, Result};
use dafc_ops::Dim;
use ort::session::Session;
use ort::value::{Outlet, Tensor, ValueType};
use std::path::PathBuf;
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// A fresh file prefix under the temp dir for one session's profile (onnxruntime appends a
/// date and `.json`).
fn profile_prefix() -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let k = NEXT.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("dafc-ort-profile-{}-{k}", std::process::id()))
}

/// onnxruntime enters a custom domain into ONNX's process-wide domain/version map with an
/// unsynchronised check-then-insert when a session is created. Two sessions created at the
/// same moment, both new to `ai.dafstereo`, can both insert, and the second fails with
/// "Trying to add a domain to DomainToVersion map, but the domain is already exist" (seen in
/// CI, where tests create sessions in parallel). So session creation with our domain is
/// serialised until one has succeeded; after that the domain is in the map and nothing
/// inserts it again, so later sessions are created concurrently. Sessions without our domain
/// read that map while loading, so they wait too until then (reading a map while another
/// thread inserts is no safer).
fn first_registration_serialised<T>(
    registers: bool,
    build: impl FnOnce() -> ort::Result<T>,
) -> ort::Result<T> {
    static REGISTERED: AtomicBool = AtomicBool::new(false);
    static FIRST: Mutex<()> = Mutex::new(());
    if REGISTERED.load(Ordering::Acquire) {
        return build();
    }
    // A poisoned lock only means an earlier creation panicked; the map is still consistent.
    let _first = FIRST.lock().unwrap_or_else(|p| p.into_inner());
    let result = build();
    if registers && result.is_ok() {
        REGISTERED.store(true, Ordering::Release);
    }
    result
}

pub struct OrtBackend {
    label: String,
    session: Session,
    /// onnxruntime's profiler is on (the trace goes to a file under the temp dir).
    profiling: bool,
    pub inputs: Vec<IoInfo>,
    pub outputs: Vec<IoInfo>,
    /// What the load-time rewrites changed.
    pub rewrites: RewriteReport,
}

fn io(outlets: &[Outlet]) -> Vec<IoInfo> {
    outlets
        .iter()
        .map(|o| {
            let shape = match o.dtype() {
                // ORT reports an unknown shape as rank 0 (as it would a scalar, which no dafc
                // model takes): treat it as unknown so the session does not refuse every input.
                ValueType::Tensor { shape, .. } if shape.is_empty() => None,
                ValueType::Tensor {
                    shape,
                    dimension_symbols,
                    ..
                } => Some(
                    shape
                        .iter()
                        .enumerate()
                        .map(|(k, &d)| {
                            if d >= 0 {
                                Dim::Known(d as usize)
                            } else {
                                let s = dimension_symbols.get(k).cloned().unwrap_or_default();
                                Dim::Symbol(if s.is_empty() { "?".into() } else { s })
                            }
                        })
                        .collect(),
                ),
                _ => None,
            };
            IoInfo {
                name: o.name().to_string(),
                shape,
            }
        })
        .collect()
}

impl OrtBackend {
    /// `with_dafc_ops = false` loads the model on stock onnxruntime: custom nodes then run
    /// their function bodies (used by `dafc check`).
    /// `profile` turns onnxruntime's profiler on for [`Self::run_profiled`].
    /// `rewrite` applies [`crate::rewrite::rewrite`] first (needs `with_dafc_ops`).
    pub fn new(
        label: &str,
        bytes: &[u8],
        threads: Threads,
        with_dafc_ops: bool,
        profile: bool,
        rewrite: bool,
    ) -> Result<Self> {
        let env = environment().map_err(|e| anyhow!("model {label}: {e:#}"))?;
        let (rewritten, rewrites) = if rewrite && with_dafc_ops {
            crate::rewrite::rewrite_bytes(label, bytes)?
        } else {
            (None, RewriteReport::default())
        };
        let bytes = rewritten.as_deref().unwrap_or(bytes);
        let build = || -> ort::Result<Session> {
            let mut b = Session::builder(&env)?.with_intra_threads(threads.0.max(1))?;
            if with_dafc_ops {
                // dafc's kernels run their own threads inside onnxruntime's graph; onnxruntime's
                // idle intra-op workers spin by default and take the cores from them (PSMNet
                // 3.70 → 3.40 s with spinning off, GCNet 1.31 → 1.26 s, GANet 9.11 → 8.83 s).
                b = b.with_intra_op_spinning(false)?;
            }
            if profile {
                b = b.with_profiling(profile_prefix())?;
            }
            if with_dafc_ops {
                b = b.with_operators(operator_domain(threads)?)?;
                // Registered with ours (also when unused) so that the first session to register
                // a dafc domain registers both, under `first_registration_serialised`.
                b = b.with_operators(runtime_domain(threads)?)?;
            }
            b.commit_from_memory(bytes)
        };
        let session = first_registration_serialised(with_dafc_ops, build)
            .map_err(|e| anyhow!("model {label}: onnxruntime cannot load it: {e}"))?;
        let inputs = io(session.inputs());
        let outputs = io(session.outputs());
        Ok(OrtBackend {
            label: label.to_string(),
            session,
            profiling: profile,
            inputs,
            outputs,
            rewrites,
        })
    }

    /// [`Self::run`], then onnxruntime's profile of that run (the session's last). This ends
    /// the profiler: a session is profiled once.
    pub fn run_profiled(
        &mut self,
        inputs: Vec<NamedTensor>,
    ) -> Result<(Vec<NamedTensor>, Profile)> {
        if !self.profiling {
            bail!(
                "model {}: the onnxruntime session was not created with profiling on",
                self.label
            );
        }
        let outs = self.run(inputs)?;
        self.profiling = false;
        let file = self
            .session
            .end_profiling()
            .map_err(|e| anyhow!("model {}: ending the onnxruntime profile: {e}", self.label))?;
        let path = PathBuf::from(file);
        let profile = parse_ort_trace(&path);
        let _ = std::fs::remove_file(&path);
        Ok((outs, profile?))
    }

    /// Run with inputs already ordered and checked against [`Self::inputs`].
    pub fn run(&mut self, inputs: Vec<NamedTensor>) -> Result<Vec<NamedTensor>> {
        let label = self.label.clone();
        let mut values = Vec::with_capacity(inputs.len());
        for (name, shape, data) in inputs {
            let t = Tensor::from_array((shape, data))
                .map_err(|e| anyhow!("model {label}: input {name}: {e}"))?;
            values.push((name, t.into_dyn()));
        }
        let outs = self
            .session
            .run(values)
            .map_err(|e| anyhow!("model {label}: {e}"))?;
        let mut result = Vec::new();
        for info in &self.outputs {
            let v = outs
                .get(&info.name)
                .ok_or_else(|| anyhow!("model {label}: output {} missing", info.name))?;
            let (shape, data) = v
                .try_extract_tensor::<f32>()
                .map_err(|e| anyhow!("model {label}: output {}: {e}", info.name))?;
            result.push((
                info.name.clone(),
                shape.iter().map(|&d| d as usize).collect(),
                data.to_vec(),
            ));
        }
        Ok(result)
    }
}
