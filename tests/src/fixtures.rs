//! The op-level fixtures of `reference/ops/<case>/`: `model.onnx`, `input_<name>.npy`,
//! `output.npy`, `meta.json`.

use anyhow::{anyhow, Context, Result};
use dafc_ops::{Tensor, TensorView};
use std::path::PathBuf;

/// The reference data folder: `$DAFC_REFERENCE`, else `../shared/reference` beside the repository.
pub fn reference_dir() -> PathBuf {
    std::env::var_os("DAFC_REFERENCE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../shared/reference"
            ))
        })
}

/// One op case, loaded.
#[derive(Debug, Clone)]
pub struct OpCase {
    pub name: String,
    pub dir: PathBuf,
    pub op_type: String,
    /// Inputs in the op's schema order (only those the case has): name, shape, data.
    pub inputs: Vec<(String, Vec<usize>, Vec<f32>)>,
    pub output: Tensor,
    pub meta: serde_json::Value,
}

impl OpCase {
    pub fn model_path(&self) -> PathBuf {
        self.dir.join("model.onnx")
    }

    /// The contract's view of the inputs (schema slots, `None` for an absent optional one).
    pub fn slots(&self) -> Vec<Option<TensorView<'_>>> {
        let schema = dafc_ops::schema(&self.op_type).expect("fixture op is one of ours");
        schema
            .inputs
            .iter()
            .map(|spec| {
                self.inputs
                    .iter()
                    .find(|(n, _, _)| n == spec.name)
                    .map(|(_, s, d)| TensorView::new(s, d))
            })
            .collect()
    }

    /// The attributes recorded in `meta.json`, as the contract reads them.
    pub fn op(&self) -> Result<dafc_ops::DafOp> {
        let mut map = dafc_ops::AttrMap::new();
        if let Some(attrs) = self.meta["attributes"].as_object() {
            for (k, v) in attrs {
                map = if v.is_i64() {
                    map.int(k, v.as_i64().unwrap())
                } else {
                    map.float(
                        k,
                        v.as_f64().ok_or_else(|| {
                            anyhow!("{}: attribute {k} is not a number", self.name)
                        })? as f32,
                    )
                };
            }
        }
        dafc_ops::DafOp::from_attributes(&self.op_type, &map)
            .map_err(|e| anyhow!("{}: {e}", self.name))
    }

    /// `max|output|`, for the tolerance.
    pub fn max_abs_ref(&self) -> f32 {
        self.output.data.iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }
}

fn read_npy(path: &std::path::Path) -> Result<(Vec<usize>, Vec<f32>)> {
    dafc_formats::npy::read_f32(path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Load one case folder.
pub fn load_case(dir: PathBuf) -> Result<OpCase> {
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("meta.json"))
            .with_context(|| format!("{}: meta.json", dir.display()))?,
    )?;
    let op_type = meta["op"]
        .as_str()
        .ok_or_else(|| anyhow!("{name}: meta.json has no op"))?
        .to_string();
    let schema =
        dafc_ops::schema(&op_type).ok_or_else(|| anyhow!("{name}: unknown op {op_type}"))?;
    let mut inputs = Vec::new();
    for spec in schema.inputs {
        let p = dir.join(format!("input_{}.npy", spec.name));
        if p.exists() {
            let (s, d) = read_npy(&p)?;
            inputs.push((spec.name.to_string(), s, d));
        } else if !spec.optional {
            return Err(anyhow!("{name}: missing {}", p.display()));
        }
    }
    let (shape, data) = read_npy(&dir.join("output.npy"))?;
    Ok(OpCase {
        name,
        dir,
        op_type,
        inputs,
        output: Tensor { shape, data },
        meta,
    })
}

/// Every case of `reference/ops/`, sorted by name. Panics if there are none: a test that
/// silently checks nothing is worse than a failing one.
pub fn op_cases() -> Vec<OpCase> {
    let root = reference_dir().join("ops");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap_or_else(|e| panic!("{}: {e}", root.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("model.onnx").exists())
        .collect();
    dirs.sort();
    assert!(!dirs.is_empty(), "no op cases under {}", root.display());
    dirs.into_iter()
        .map(|d| load_case(d).unwrap_or_else(|e| panic!("{e:#}")))
        .collect()
}
