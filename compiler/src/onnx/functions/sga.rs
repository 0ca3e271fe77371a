//! `SemiGlobalAggregation` body: one `Scan` per direction over the scan lines' positions, then
//! the strict-`<` max-combine down, up, right, left.
//!
//! A direction scans X [N,C,D,H,W] and its weights [N,C,5,H,W] along H (down/up) or W
//! (right/left), backwards for up/left (`scan_*_directions` = 1), so each step sees one line
//! position `c` [N,C,D,L] and `g` [N,C,5,L] for all lines at once, and carries the previous
//! position's aggregate `A` [N,C,D,L] plus a bool "first position" flag. One step is §1.4:
//!
//! ```text
//! first:     A' = c·w0 + c·w1 + c·w2 + c·w3 + c·w4
//! otherwise: A' = c·w0 + A[d]·w1 + A[d−1]·w2 + A[d+1]·w3 + max_i A[i]·w4
//!            with A[−1], A[D] replaced by the current input c[d]
//! ```
//!
//! The flag selects c for every term with `Where`, so the first position is the same 5-term
//! sum in the same order, and H or W = 1 needs no special case. The d∓1 terms are Concats of
//! a D−1 slice of A with the first/last plane of c. Mul then Add, in the reference's order, so
//! the body reproduces the reference kernel bit for bit on finite data. The max term is a
//! ReduceMax; for finite data that equals the kernel's first-index argmax followed by a read,
//! but a NaN in A propagates through ReduceMax where the kernel's strict `<` skips it.

use super::builder::{attr_graph, vi, Builder, END};
use crate::onnx::proto;
use dafc_ops::ops::sga::{Direction, DIRECTIONS, TAPS};
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::{FunctionProto, GraphProto};

/// The Scan body of one direction.
fn step(outer: &Builder, tag: &str) -> GraphProto {
    let mut b = outer.sub(&format!("{tag}_"));
    let (a, first, c, g) = (b.fresh("a"), b.fresh("first"), b.fresh("c"), b.fresh("g"));
    let ws = b.split(&g, 2, TAPS); // each [N,C,1,L], broadcast over D
    let m = b.op(
        "ReduceMax",
        &[&a],
        vec![
            proto::attr_ints("axes", &[2]),
            proto::attr_int("keepdims", 1),
        ],
    );
    let c_lo = b.slice(&c, &[0], &[1], &[2]);
    let a_lo = b.slice(&a, &[0], &[-1], &[2]);
    let prev = b.concat(&[&c_lo, &a_lo], 2); // A[d−1], c[0] at d = 0
    let a_hi = b.slice(&a, &[1], &[END], &[2]);
    let c_hi = b.slice(&c, &[-1], &[END], &[2]);
    let next = b.concat(&[&a_hi, &c_hi], 2); // A[d+1], c[D−1] at d = D−1
    let t1 = b.op("Where", &[&first, &c, &a], vec![]);
    let t2 = b.op("Where", &[&first, &c, &prev], vec![]);
    let t3 = b.op("Where", &[&first, &c, &next], vec![]);
    let t4 = b.op("Where", &[&first, &c, &m], vec![]);
    let mut acc = b.mul(&c, &ws[0]);
    for (t, w) in [&t1, &t2, &t3, &t4].into_iter().zip(&ws[1..]) {
        let prod = b.mul(t, w);
        acc = b.add(&acc, &prod);
    }
    let no = b.const_bool(false);
    let out = b.op("Identity", &[&acc], vec![]);
    let inputs = vec![
        vi(&a, DataType::FLOAT),
        vi(&first, DataType::BOOL),
        vi(&c, DataType::FLOAT),
        vi(&g, DataType::FLOAT),
    ];
    let outputs = vec![
        vi(&acc, DataType::FLOAT),
        vi(&no, DataType::BOOL),
        vi(&out, DataType::FLOAT),
    ];
    b.graph(&format!("sga_{tag}_step"), inputs, outputs)
}

pub fn body(dafop: &dafc_ops::DafOp) -> FunctionProto {
    let mut b = Builder::new();
    let yes = b.const_bool(true);
    let mut results = Vec::new();
    for (dir, g) in DIRECTIONS
        .into_iter()
        .zip(["G_down", "G_up", "G_right", "G_left"])
    {
        let (axis, rev, tag) = match dir {
            Direction::Down => (3, 0, "down"),
            Direction::Up => (3, 1, "up"),
            Direction::Right => (4, 0, "right"),
            Direction::Left => (4, 1, "left"),
        };
        // The initial A only fixes the state's shape: the first step ignores it.
        let row = b.slice("X", &[0], &[1], &[axis]);
        let init = b.squeeze(&row, &[axis]);
        let body = step(&b, tag);
        let outs = [
            b.fresh("a_last"),
            b.fresh("first_last"),
            b.fresh(&format!("agg_{tag}")),
        ];
        let refs: Vec<&str> = outs.iter().map(String::as_str).collect();
        let name = format!("n{}_Scan_{tag}", b.nodes.len());
        b.nodes.push(proto::node(
            &name,
            "Scan",
            "",
            &[&init, &yes, "X", g],
            &refs,
            vec![
                attr_graph("body", body),
                proto::attr_int("num_scan_inputs", 2),
                proto::attr_ints("scan_input_axes", &[axis, axis]),
                proto::attr_ints("scan_input_directions", &[rev, rev]),
                proto::attr_ints("scan_output_axes", &[axis]),
                proto::attr_ints("scan_output_directions", &[rev]),
            ],
        ));
        results.push(outs[2].clone());
    }
    // out = down; out = where(out < a, a, out) for a = up, right, left (strict <, NaN-sticky)
    let mut out = results[0].clone();
    for (i, a) in results[1..].iter().enumerate() {
        let lt = b.op("Less", &[&out, a], vec![]);
        if i == 2 {
            b.op_to("Where", &[&lt, a, &out], "Y", vec![]);
        } else {
            out = b.op("Where", &[&lt, a, &out], vec![]);
        }
    }
    b.function(
        dafop,
        "SemiGlobalAggregation body: four Scans (down, up, right, left) and the max-combine",
    )
}
