//! What the criterion benches share: seeded inputs, one-node ONNX models, and per-sample timing
//! for the summary tables they print after criterion's own report. Each bench uses a part.
#![allow(dead_code)]

use criterion::{Criterion, SamplingMode};
use std::sync::Mutex;
use std::time::Instant;
use tract_onnx::pb;

/// `n` values of a seeded xorshift generator, uniform in [-1, 1) scaled by `scale`.
pub fn values(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 23) as f32 - 1.0) * scale
        })
        .collect()
}

pub fn ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

/// A float32 tensor of fixed shape, for a graph's inputs and outputs.
pub fn value_info(name: &str, dims: &[usize]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    let dim = dims
        .iter()
        .map(|&d| Dimension {
            value: Some(Value::DimValue(d as i64)),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

pub fn initializer(name: &str, dims: &[usize], data: Vec<f32>) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        float_data: data,
        ..Default::default()
    }
}

/// A model of one standard-ONNX node (opset 17) reading input `X` and the `initializers`,
/// writing `Y`.
pub fn one_node_model(
    node: pb::NodeProto,
    initializers: Vec<pb::TensorProto>,
    x: &[usize],
    y: &[usize],
) -> pb::ModelProto {
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(pb::GraphProto {
            name: node.name.clone(),
            node: vec![node],
            initializer: initializers,
            input: vec![value_info("X", x)],
            output: vec![value_info("Y", y)],
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// Every sample's time per iteration, by "group/id", for the summary tables.
static TIMES: Mutex<Vec<(String, f64)>> = Mutex::new(Vec::new());

/// Benchmark `f` under criterion while recording each sample's time per iteration. `flat`:
/// the same (small) iteration count per sample, for work that takes about a second.
pub fn measure(c: &mut Criterion, group: &str, id: &str, flat: bool, mut f: impl FnMut()) {
    let key = format!("{group}/{id}");
    let mut g = c.benchmark_group(group);
    if flat {
        g.sampling_mode(SamplingMode::Flat);
    }
    g.bench_function(id, |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            let el = t.elapsed();
            TIMES
                .lock()
                .unwrap()
                .push((key.clone(), el.as_secs_f64() / iters as f64));
            el
        })
    });
    g.finish();
}

/// The recorded times per iteration of "group/id", sorted.
fn sorted_times(key: &str) -> Vec<f64> {
    let mut v: Vec<f64> = TIMES
        .lock()
        .unwrap()
        .iter()
        .filter(|(k, _)| k == key)
        .map(|(_, t)| *t)
        .collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// The median recorded time per iteration of "group/id" (NaN if it never ran).
pub fn median(key: &str) -> f64 {
    let v = sorted_times(key);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The best (lowest) recorded time per iteration of "group/id" (NaN if it never ran).
pub fn best(key: &str) -> f64 {
    sorted_times(key).first().copied().unwrap_or(f64::NAN)
}
