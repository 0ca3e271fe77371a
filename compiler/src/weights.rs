//! Binding weights to a graph's parameters, by the reference's own names.
//!
//! Binding is strict (unlike the reference's `load_state_dict(strict=False)`): every parameter
//! the eval graph reads must be present with the right shape; an unexpected key is an error
//! unless it is one the network declares as unused in eval, which is reported as ignored.

use dafc_formats::dtype::TensorData;
use dafc_formats::state_dict::{Entry, StateDict};
use dafc_models::ir::{BnFormula, Graph, ParamRole};
use std::collections::HashMap;
use std::fmt::Write as _;

/// Parameter values by name (f32; `num_batches_tracked` is never bound).
#[derive(Debug, Clone, Default)]
pub struct Weights {
    pub values: HashMap<String, Vec<f32>>,
    /// Where the weights came from, for the model's metadata.
    pub source: String,
    /// Keys of the file that the eval graph does not read (known unused parameters).
    pub ignored: Vec<String>,
}

/// A binding failure: lists every problem at once.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}: the weights do not fit {variant}:\n{details}")]
pub struct BindError {
    pub source_name: String,
    pub variant: String,
    pub details: String,
}

/// Options of [`bind`].
#[derive(Debug, Clone, Copy, Default)]
pub struct BindOptions {
    /// Fill missing parameters with synthetic values instead of failing (`--allow-missing`).
    pub allow_missing: bool,
}

/// Bind `sd` to `graph`'s parameters.
pub fn bind(
    graph: &Graph,
    sd: &StateDict,
    source: &str,
    opts: BindOptions,
) -> Result<Weights, BindError> {
    let mut problems = String::new();
    let mut values = HashMap::new();
    let mut missing = Vec::new();
    for p in &graph.params {
        if p.role == ParamRole::BnCount {
            continue; // optional in old checkpoints, unused in eval
        }
        match sd.get(&p.name) {
            None => missing.push(p.name.clone()),
            Some(e) => match f32_values(e) {
                Some(v) if e.shape == p.shape => {
                    values.insert(p.name.clone(), v);
                }
                Some(_) => {
                    let _ = writeln!(
                        problems,
                        "  shape mismatch: {} is {:?} in the file, the network needs {:?}",
                        p.name, e.shape, p.shape
                    );
                }
                None => {
                    let _ = writeln!(
                        problems,
                        "  dtype mismatch: {} is {:?} in the file, the network needs float",
                        p.name, e.dtype
                    );
                }
            },
        }
    }
    if !missing.is_empty() {
        if opts.allow_missing {
            let synth = synthetic(graph, 20201015);
            for m in &missing {
                if let Some(v) = synth.values.get(m) {
                    values.insert(m.clone(), v.clone());
                }
            }
        } else {
            let _ = writeln!(
                problems,
                "  {} missing key(s): {}",
                missing.len(),
                list(&missing)
            );
        }
    }
    let mut ignored = Vec::new();
    let mut unexpected = Vec::new();
    for name in sd.names() {
        match graph.param(name) {
            Some(p) if p.value.is_none() || p.role == ParamRole::BnCount => {
                ignored.push(name.to_string())
            }
            Some(_) => {}
            None => unexpected.push(name.to_string()),
        }
    }
    if !unexpected.is_empty() {
        let _ = writeln!(
            problems,
            "  {} unexpected key(s): {}",
            unexpected.len(),
            list(&unexpected)
        );
    }
    if !problems.is_empty() {
        return Err(BindError {
            source_name: source.to_string(),
            variant: graph.name.clone(),
            details: problems.trim_end().to_string(),
        });
    }
    let mut w = Weights {
        values,
        source: source.to_string(),
        ignored,
    };
    apply_bn_formulas(graph, &mut w);
    Ok(w)
}

fn list(names: &[String]) -> String {
    const SHOWN: usize = 12;
    let mut s = names
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        let _ = write!(s, ", ... ({} more)", names.len() - SHOWN);
    }
    s
}

fn f32_values(e: &Entry) -> Option<Vec<f32>> {
    match &e.data {
        TensorData::F32(v) => Some(v.clone()),
        _ => None,
    }
}

/// The GANet-lib SyncBatchNorm divides by `sqrt((σ²+μ²)−μ²+ε)` computed in f32 (ops.md Q14):
/// store that rebuilt variance so a standard BatchNormalization node reproduces it exactly.
fn apply_bn_formulas(graph: &Graph, w: &mut Weights) {
    for p in &graph.params {
        if p.role == ParamRole::BnVar && p.bn_formula == Some(BnFormula::GanetSync) {
            let mean_name = p
                .name
                .strip_suffix("running_var")
                .map(|s| format!("{s}running_mean"));
            let mean = mean_name.and_then(|m| w.values.get(&m).cloned());
            if let (Some(mean), Some(var)) = (mean, w.values.get_mut(&p.name)) {
                for (v, m) in var.iter_mut().zip(&mean) {
                    let m2 = m * m;
                    *v = (*v + m2) - m2;
                }
            }
        }
    }
}

/// Deterministic synthetic weights (for exports without `--weights`): He-normal convolutions,
/// small biases, BN near identity. Not trained: the output means nothing, the graph is real.
pub fn synthetic(graph: &Graph, seed: u64) -> Weights {
    let mut values = HashMap::new();
    for p in &graph.params {
        if p.role == ParamRole::BnCount {
            continue;
        }
        let n: usize = p.shape.iter().product();
        let mut rng = SplitMix64::new(seed ^ fnv1a(&p.name));
        let v: Vec<f32> = match p.role {
            ParamRole::Weight => {
                let fan_in: usize = p.shape.iter().skip(1).product::<usize>().max(1);
                let std = (2.0 / fan_in as f64).sqrt();
                (0..n).map(|_| (rng.normal() * std) as f32).collect()
            }
            ParamRole::Bias | ParamRole::BnBias | ParamRole::BnMean => {
                (0..n).map(|_| (rng.normal() * 0.02) as f32).collect()
            }
            ParamRole::BnWeight => (0..n).map(|_| (1.0 + rng.normal() * 0.05) as f32).collect(),
            ParamRole::BnVar => (0..n)
                .map(|_| (0.75 + 0.5 * rng.uniform()) as f32)
                .collect(),
            ParamRole::BnCount => unreachable!(),
        };
        values.insert(p.name.clone(), v);
    }
    Weights {
        values,
        source: format!("synthetic (seed {seed}, not trained)"),
        ignored: vec![],
    }
}

fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// A tiny, well-known PRNG (SplitMix64): reproducible synthetic weights need no dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Box–Muller.
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}
