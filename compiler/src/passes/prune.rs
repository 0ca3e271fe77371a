//! Remove what no graph output depends on: nodes, and the parameters and constants only they read.

use dafc_models::ir::{Graph, ValueId};
use std::collections::HashSet;

/// Returns the number of nodes removed.
pub fn run(g: &mut Graph) -> usize {
    let mut live: HashSet<ValueId> = g.outputs.iter().copied().collect();
    let mut keep = vec![false; g.nodes.len()];
    // nodes are in topological order: one backward sweep suffices
    for (i, n) in g.nodes.iter().enumerate().rev() {
        if n.outputs.iter().any(|o| live.contains(o)) {
            keep[i] = true;
            live.extend(n.inputs.iter().flatten().copied());
        }
    }
    let before = g.nodes.len();
    let mut it = keep.iter();
    g.nodes.retain(|_| *it.next().unwrap_or(&true));
    for p in &mut g.params {
        if p.value.is_some_and(|v| !live.contains(&v)) {
            p.value = None;
        }
    }
    g.constants.retain(|(v, _)| live.contains(v));
    before - g.nodes.len()
}
