//! Where the time of one whole-model run goes, by op type.
//!
//! tract: every node of the optimized plan is timed around its evaluation (so the op types are
//! tract's own, after its rewrites: a `Conv` may appear as `Conv` or `OptMatMul`, our ops keep
//! their names). onnxruntime: its own profiler writes a JSON trace; the node events of the
//! last `model_run` are summed per `op_name` (our ops appear by their op type too).

use anyhow::{anyhow, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

/// The time of one op type in one run.
#[derive(Debug, Clone, PartialEq)]
pub struct OpTime {
    pub op_type: String,
    /// how many nodes of this type ran
    pub nodes: usize,
    pub seconds: f64,
}

/// One run's time by op type, the most expensive first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    pub ops: Vec<OpTime>,
}

impl Profile {
    /// The sum over op types (the run's time spent inside nodes).
    pub fn total_seconds(&self) -> f64 {
        self.ops.iter().map(|o| o.seconds).sum()
    }
}

/// Accumulates node times by op type.
#[derive(Default)]
pub(crate) struct Totals(BTreeMap<String, (usize, Duration)>);

impl Totals {
    pub(crate) fn add(&mut self, op_type: &str, time: Duration) {
        let e = self.0.entry(op_type.to_string()).or_default();
        e.0 += 1;
        e.1 += time;
    }

    pub(crate) fn into_profile(self) -> Profile {
        let mut ops: Vec<OpTime> = self
            .0
            .into_iter()
            .map(|(op_type, (nodes, t))| OpTime {
                op_type,
                nodes,
                seconds: t.as_secs_f64(),
            })
            .collect();
        ops.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
        Profile { ops }
    }
}

/// The node events of the last `model_run` in an onnxruntime profile (a JSON array of trace
/// events: `{"cat": "Node", "name": "<node>_kernel_time", "ts": µs, "dur": µs,
/// "args": {"op_name": ...}}` and `{"cat": "Session", "name": "model_run", ...}`).
pub(crate) fn parse_ort_trace(path: &Path) -> Result<Profile> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("onnxruntime profile {}", path.display()))?;
    parse_ort_trace_text(&text).with_context(|| format!("onnxruntime profile {}", path.display()))
}

pub(crate) fn parse_ort_trace_text(text: &str) -> Result<Profile> {
    let events: Vec<serde_json::Value> =
        serde_json::from_str(text).map_err(|e| anyhow!("not a JSON array of events: {e}"))?;
    let num = |e: &serde_json::Value, k: &str| e.get(k).and_then(serde_json::Value::as_f64);
    let str_of = |e: &serde_json::Value, k: &str| {
        e.get(k)
            .and_then(serde_json::Value::as_str)
            .map(str::to_string)
    };
    let last_run = events
        .iter()
        .filter(|e| str_of(e, "name").as_deref() == Some("model_run"))
        .filter_map(|e| Some((num(e, "ts")?, num(e, "dur")?)))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .ok_or_else(|| anyhow!("no model_run event (was the model run?)"))?;
    let (start, end) = (last_run.0, last_run.0 + last_run.1);
    let mut totals = Totals::default();
    for e in &events {
        if str_of(e, "cat").as_deref() != Some("Node") {
            continue;
        }
        if !str_of(e, "name").is_some_and(|n| n.ends_with("_kernel_time")) {
            continue;
        }
        let (Some(ts), Some(dur)) = (num(e, "ts"), num(e, "dur")) else {
            continue;
        };
        if ts < start || ts > end {
            continue;
        }
        let op = e
            .get("args")
            .and_then(|a| a.get("op_name"))
            .and_then(serde_json::Value::as_str)
            .unwrap_or("?");
        totals.add(op, Duration::from_secs_f64(dur.max(0.0) * 1e-6));
    }
    Ok(totals.into_profile())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_last_run_is_counted_by_op_type() {
        let trace = r#"[
          {"cat":"Session","name":"model_run","ts":100,"dur":50},
          {"cat":"Node","name":"a_kernel_time","ts":110,"dur":7,"args":{"op_name":"Conv"}},
          {"cat":"Session","name":"model_run","ts":200,"dur":100},
          {"cat":"Node","name":"a_fence_before","ts":205,"dur":1,"args":{"op_name":"Conv"}},
          {"cat":"Node","name":"a_kernel_time","ts":210,"dur":30,"args":{"op_name":"Conv"}},
          {"cat":"Node","name":"b_kernel_time","ts":250,"dur":20,"args":{"op_name":"Conv"}},
          {"cat":"Node","name":"s_kernel_time","ts":280,"dur":40,"args":{"op_name":"SemiGlobalAggregation"}}
        ]"#;
        let p = parse_ort_trace_text(trace).unwrap();
        assert_eq!(p.ops.len(), 2);
        assert_eq!(p.ops[0].op_type, "Conv");
        assert_eq!(p.ops[0].nodes, 2);
        assert!((p.ops[0].seconds - 50e-6).abs() < 1e-12);
        assert_eq!(p.ops[1].op_type, "SemiGlobalAggregation");
        assert!((p.total_seconds() - 90e-6).abs() < 1e-12);
    }

    #[test]
    fn a_trace_without_a_run_is_an_error() {
        let e = parse_ort_trace_text("[]").unwrap_err();
        assert!(e.to_string().contains("model_run"), "{e}");
        assert!(parse_ort_trace_text("{").is_err());
    }
}
