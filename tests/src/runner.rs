//! Running an op case on a backend and checking it against both oracles: the fixture's
//! `output.npy` (PyTorch) and the op contract's reference kernel.

use crate::compare::{check_close, Tolerance};
use crate::fixtures::OpCase;
use anyhow::{anyhow, Result};
use dafc_runtime::{Backend, NamedTensor, Session, SessionOptions, Threads};

/// The errors of one case against the two oracles.
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub case: String,
    pub op_type: String,
    pub vs_fixture: f32,
    pub vs_contract: f32,
}

pub fn options(backend: Backend) -> SessionOptions {
    SessionOptions {
        backend,
        threads: Threads(2),
        ..Default::default()
    }
}

/// Run `model` (bytes) on `backend` with `inputs`; the single output.
pub fn run_model(
    backend: Backend,
    label: &str,
    model: &[u8],
    inputs: Vec<NamedTensor>,
) -> Result<NamedTensor> {
    let mut s = Session::from_bytes(model, label, options(backend))?;
    let mut outs = s.run(inputs)?;
    outs.pop().ok_or_else(|| anyhow!("{label}: no output"))
}

/// Run `case` from its file on `backend` and compare with both oracles.
pub fn check_case(case: &OpCase, backend: Backend) -> Result<CaseResult> {
    let mut s = Session::load(case.model_path(), options(backend))?;
    let out = s.run(case.inputs.clone())?;
    let (name, shape, data) = out
        .into_iter()
        .next()
        .ok_or_else(|| anyhow!("{}: no output", case.name))?;
    anyhow::ensure!(
        name == "Y",
        "{}: output is named {name}, expected Y",
        case.name
    );
    let tol = Tolerance::for_op(&case.op_type);
    let what = format!("{} on {backend:?}", case.name);
    let vs_fixture = check_close(
        &format!("{what} vs output.npy"),
        &shape,
        &data,
        &case.output.shape,
        &case.output.data,
        tol,
    )
    .map_err(|e| anyhow!(e))?;
    let reference = case
        .op()?
        .reference(&case.slots())
        .map_err(|e| anyhow!("{}: {e}", case.name))?;
    let vs_contract = check_close(
        &format!("{what} vs dafc_ops reference"),
        &shape,
        &data,
        &reference.shape,
        &reference.data,
        tol,
    )
    .map_err(|e| anyhow!(e))?;
    Ok(CaseResult {
        case: case.name.clone(),
        op_type: case.op_type.clone(),
        vs_fixture,
        vs_contract,
    })
}

/// Check every case; print one line per case and panic listing all failures.
pub fn check_all(cases: &[OpCase], backend: Backend) -> Vec<CaseResult> {
    let mut ok = Vec::new();
    let mut failed = Vec::new();
    for case in cases {
        match check_case(case, backend) {
            Ok(r) => {
                eprintln!(
                    "{backend:?} {:<28} {:<24} max|Δ| vs output.npy {:.3e}, vs dafc_ops {:.3e}",
                    r.case, r.op_type, r.vs_fixture, r.vs_contract
                );
                ok.push(r);
            }
            Err(e) => failed.push(format!("{}: {e:#}", case.name)),
        }
    }
    assert!(
        failed.is_empty(),
        "{} of {} cases failed on {backend:?}:\n{}",
        failed.len(),
        cases.len(),
        failed.join("\n")
    );
    ok
}

/// Deterministic pseudo-random values in [-1, 1) (no rand dependency; the values only need
/// to be varied).
pub fn pseudo_random(n: usize, seed: u64) -> Vec<f32> {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}
