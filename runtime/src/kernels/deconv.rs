//! A 3-D transposed convolution (ONNX `ConvTranspose`, NCDHW f32, any kernel, stride, padding
//! and output padding; dilation 1, one group) by polyphase decomposition.
//!
//! With stride `s` on an axis, output `o = s·q + r` receives only the taps `k ≡ r + pad (mod s)`,
//! each from input `q + (r + pad − k)/s`: every phase `r` is an ordinary stride-1 convolution with
//! a sub-kernel. One work item is one output row `(n, oz, oy)`; its `s` phases along x are each
//! one GEMM `C[cout × Qx] = A_r[cout × K] · P[K × Qx]`, with `A_r` the phase's weights (packed
//! once) and `P` the input rows the phase's taps read (K = cin × taps, zero rows where a tap
//! falls outside the input), and `C` is written to every `s`-th element of the row.
//!
//! This is what tract lacks: it multiplies into a column buffer of `cout·k³` rows for the whole
//! input and then scatters it (for one GANet layer a 855 MB buffer at ~11 GFLOP/s). Here no
//! product is computed that lands outside the output, and the working set of an item is a few
//! hundred KB.

use super::pool::{self, SharedOut};
use super::Threads;
use dafc_ops::OpError;

const OP: &str = "ConvTranspose3d";

/// Output rows of one y phase per GEMM: wide enough to amortise packing the phase's weights
/// (GANet: cout 32, K up to 512, 88 columns per row), small enough that the patch matrix
/// (K × ROWS·Qx) stays in L2.
const ROWS: usize = 4;

/// The geometry of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Axis {
    pub kernel: usize,
    pub stride: usize,
    pub pad_begin: usize,
    pub pad_end: usize,
    pub output_padding: usize,
}

impl Axis {
    /// `(i − 1)·s − pads + k + output_padding`, or `None` if that is not positive.
    pub fn output_len(&self, input: usize) -> Option<usize> {
        let full = (input.checked_sub(1)?) * self.stride + self.kernel + self.output_padding;
        full.checked_sub(self.pad_begin + self.pad_end)
            .filter(|&o| o > 0)
    }

    /// The taps of phase `r` and their input offsets: `(k, (r + pad − k)/s)`.
    fn taps(&self, r: usize) -> Vec<(usize, isize)> {
        let s = self.stride as isize;
        (0..self.kernel)
            .filter(|&k| (r as isize + self.pad_begin as isize - k as isize).rem_euclid(s) == 0)
            .map(|k| (k, (r as isize + self.pad_begin as isize - k as isize) / s))
            .collect()
    }
}

/// The output's spatial size for input spatial size `x` (3 values), or an error naming `X` if
/// an axis comes out empty. Shared with the rewrite's shape inference (`rewrite::ops`).
pub fn output_spatial(axes: &[Axis; 3], x: &[usize]) -> Result<[usize; 3], OpError> {
    let mut o = [0; 3];
    for i in 0..3 {
        o[i] = axes[i]
            .output_len(x[i])
            .ok_or_else(|| input_err("X", format!("spatial size {x:?} gives an empty output")))?;
    }
    Ok(o)
}

/// One phase's taps on the three axes and its packed weights `A[cout × K]`, K ordered as
/// `(ci, tz, ty, tx)`.
#[derive(Debug, Clone)]
struct Phase {
    taps: [Vec<(usize, isize)>; 3],
    k: usize,
    a: Vec<f32>,
}

/// A transposed convolution with its weights split into phases once.
#[derive(Debug, Clone)]
pub struct ConvTranspose3d {
    cin: usize,
    cout: usize,
    axes: [Axis; 3],
    /// Indexed by `(rz·s_y + ry)·s_x + rx`.
    phases: Vec<Phase>,
    bias: Vec<f32>,
    relu: bool,
}

fn input_err(input: &'static str, problem: String) -> OpError {
    OpError::Input {
        op: OP,
        input,
        problem,
    }
}

impl ConvTranspose3d {
    /// `weights` in ONNX layout `[cin, cout, kd, kh, kw]` (the kernel sizes are in `axes`).
    pub fn new(
        weights: &[f32],
        cin: usize,
        cout: usize,
        axes: [Axis; 3],
        bias: Option<&[f32]>,
        relu: bool,
    ) -> Result<Self, OpError> {
        if axes.iter().any(|a| a.kernel == 0 || a.stride == 0) {
            return Err(input_err(
                "W",
                format!("kernel and stride must be positive, got {axes:?}"),
            ));
        }
        let [kd, kh, kw] = axes.map(|a| a.kernel);
        let want = cin * cout * kd * kh * kw;
        if weights.len() != want || cin == 0 || cout == 0 {
            return Err(input_err(
                "W",
                format!(
                    "has {} values, [{cin}, {cout}, {kd}, {kh}, {kw}] needs {want}",
                    weights.len()
                ),
            ));
        }
        let bias = match bias {
            Some(b) if b.len() != cout => {
                return Err(input_err(
                    "B",
                    format!("has {} values, expected {cout}", b.len()),
                ))
            }
            Some(b) => b.to_vec(),
            None => vec![0.0; cout],
        };
        let [sz, sy, sx] = axes.map(|a| a.stride);
        let mut phases = Vec::with_capacity(sz * sy * sx);
        for rz in 0..sz {
            for ry in 0..sy {
                for rx in 0..sx {
                    let taps = [axes[0].taps(rz), axes[1].taps(ry), axes[2].taps(rx)];
                    let k = cin * taps.iter().map(Vec::len).product::<usize>();
                    let mut a = vec![0.0; cout * k];
                    for co in 0..cout {
                        let mut j = 0;
                        for ci in 0..cin {
                            for &(tz, _) in &taps[0] {
                                for &(ty, _) in &taps[1] {
                                    for &(tx, _) in &taps[2] {
                                        a[co * k + j] = weights
                                            [(((ci * cout + co) * kd + tz) * kh + ty) * kw + tx];
                                        j += 1;
                                    }
                                }
                            }
                        }
                    }
                    phases.push(Phase { taps, k, a });
                }
            }
        }
        Ok(ConvTranspose3d {
            cin,
            cout,
            axes,
            phases,
            bias,
            relu,
        })
    }

    pub fn cin(&self) -> usize {
        self.cin
    }

    pub fn cout(&self) -> usize {
        self.cout
    }

    /// The output shape for input `[n, cin, d, h, w]`.
    pub fn output_shape(&self, x: [usize; 5]) -> Result<[usize; 5], OpError> {
        if x[1] != self.cin {
            return Err(input_err(
                "X",
                format!("has {} channels, W expects {}", x[1], self.cin),
            ));
        }
        let [d, h, w] = output_spatial(&self.axes, &x[2..])?;
        Ok([x[0], self.cout, d, h, w])
    }

    /// x: `[n, cin, d, h, w]` → out: [`Self::output_shape`]. Every element of `out` is written.
    pub fn run(
        &self,
        xs: [usize; 5],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        let os = self.output_shape(xs)?;
        if x.len() != xs.iter().product::<usize>() {
            return Err(input_err(
                "X",
                format!(
                    "has {} values, shape {xs:?} needs {}",
                    x.len(),
                    xs.iter().product::<usize>()
                ),
            ));
        }
        if out.len() != os.iter().product::<usize>() {
            return Err(input_err(
                "(output)",
                format!(
                    "buffer has {} values, the output {os:?} needs {}",
                    out.len(),
                    os.iter().product::<usize>()
                ),
            ));
        }
        let [n, _, od, oh, _] = os;
        let sy = self.axes[1].stride;
        // Items: output plane (ni, oz), y phase ry, ROWS consecutive rows of that phase.
        let blocks = oh.div_ceil(sy).div_ceil(ROWS);
        let shared = SharedOut::new(out);
        pool::for_each_index(
            threads,
            n * od * sy * blocks,
            Scratch::default,
            |s, item| {
                let (plane, ry, b) = (item / (sy * blocks), item / blocks % sy, item % blocks);
                let qy = (b * ROWS)..((b + 1) * ROWS).min((oh.saturating_sub(ry)).div_ceil(sy));
                if !qy.is_empty() {
                    self.rows(xs, x, os, plane / od, plane % od, ry, qy, s, shared);
                }
            },
        );
        Ok(())
    }

    /// The output rows `out[ni, :, oz, sy·q + ry, :]` for `q` in `qy`: per x phase, one GEMM
    /// over all of them (a wider GEMM amortises matrixmultiply's packing of the weights).
    #[allow(clippy::too_many_arguments)]
    fn rows(
        &self,
        xs: [usize; 5],
        x: &[f32],
        os: [usize; 5],
        ni: usize,
        oz: usize,
        ry: usize,
        qy: std::ops::Range<usize>,
        s: &mut Scratch,
        shared: SharedOut,
    ) {
        let [_, cin, id, ih, iw] = xs;
        let [_, cout, od, oh, ow] = os;
        let [sz, sy, sx] = self.axes.map(|a| a.stride);
        let (rz, qz) = (oz % sz, oz / sz);
        let plane = od * oh * ow;
        let nrows = qy.len();
        // SAFETY (every `slice` below): this item alone writes the rows (ni, co, oz, oy) of its
        // y phase and block; each window is dropped before the next is taken.
        let out_row = |co: usize, q: usize| unsafe {
            shared.slice(
                (ni * cout + co) * plane + oz * oh * ow + (sy * q + ry) * ow,
                ow,
            )
        };
        for rx in 0..sx.min(ow) {
            let qx = (ow - rx).div_ceil(sx);
            let ph = &self.phases[(rz * sy + ry) * sx + rx];
            if ph.k == 0 {
                // No tap reaches this phase (stride above the kernel): bias only.
                for co in 0..cout {
                    for q in qy.clone() {
                        let row = out_row(co, q);
                        for t in 0..qx {
                            row[rx + t * sx] = self.activate(self.bias[co]);
                        }
                    }
                }
                continue;
            }
            let cols = nrows * qx;
            s.p.clear();
            s.p.resize(ph.k * cols, 0.0);
            let mut j = 0;
            for ci in 0..cin {
                for &(_, offz) in &ph.taps[0] {
                    let iz = qz as isize + offz;
                    for &(_, offy) in &ph.taps[1] {
                        for &(_, offx) in &ph.taps[2] {
                            // t + offx in [0, iw): t in [max(0, −offx), min(qx, iw − offx))
                            let lo = (-offx).max(0) as usize;
                            let hi = (iw as isize - offx).clamp(0, qx as isize) as usize;
                            for (r, q) in qy.clone().enumerate() {
                                let iy = q as isize + offy;
                                let inside = (0..id as isize).contains(&iz)
                                    && (0..ih as isize).contains(&iy);
                                if !inside || lo >= hi {
                                    continue;
                                }
                                let src =
                                    (((ni * cin + ci) * id + iz as usize) * ih + iy as usize) * iw;
                                let from = (src as isize + lo as isize + offx) as usize;
                                let dst = j * cols + r * qx;
                                s.p[dst + lo..dst + hi].copy_from_slice(&x[from..from + (hi - lo)]);
                            }
                            j += 1;
                        }
                    }
                }
            }
            s.c.resize(cout * cols, 0.0);
            // SAFETY: A is cout × k, P is k × cols, C is cout × cols, all row-major, in bounds.
            unsafe {
                matrixmultiply::sgemm(
                    cout,
                    ph.k,
                    cols,
                    1.0,
                    ph.a.as_ptr(),
                    ph.k as isize,
                    1,
                    s.p.as_ptr(),
                    cols as isize,
                    1,
                    0.0,
                    s.c.as_mut_ptr(),
                    cols as isize,
                    1,
                );
            }
            for co in 0..cout {
                let b = self.bias[co];
                for (r, q) in qy.clone().enumerate() {
                    let row = out_row(co, q);
                    let c = &s.c[co * cols + r * qx..co * cols + (r + 1) * qx];
                    for (t, &v) in c.iter().enumerate() {
                        row[rx + t * sx] = self.activate(v + b);
                    }
                }
            }
        }
    }

    fn activate(&self, v: f32) -> f32 {
        if self.relu {
            v.max(0.0)
        } else {
            v
        }
    }
}

/// Per-thread buffers: the patch matrix P and the product C.
#[derive(Default)]
struct Scratch {
    p: Vec<f32>,
    c: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// The definition, scattering every input voxel through every tap, in f64.
    fn oracle(
        xs: [usize; 5],
        x: &[f32],
        w: &[f32],
        cout: usize,
        axes: [Axis; 3],
        bias: Option<&[f32]>,
        relu: bool,
    ) -> (Vec<f32>, [usize; 5]) {
        let [n, cin, id, ih, iw] = xs;
        let [kd, kh, kw] = axes.map(|a| a.kernel);
        let o: Vec<usize> = (0..3)
            .map(|i| axes[i].output_len(xs[2 + i]).unwrap())
            .collect();
        let mut out = vec![0f64; n * cout * o[0] * o[1] * o[2]];
        for b in 0..n {
            for ci in 0..cin {
                for z in 0..id {
                    for y in 0..ih {
                        for xx in 0..iw {
                            let v = x[(((b * cin + ci) * id + z) * ih + y) * iw + xx] as f64;
                            for co in 0..cout {
                                for a in 0..kd {
                                    for bb in 0..kh {
                                        for c in 0..kw {
                                            let pz = (z * axes[0].stride + a) as isize
                                                - axes[0].pad_begin as isize;
                                            let py = (y * axes[1].stride + bb) as isize
                                                - axes[1].pad_begin as isize;
                                            let px = (xx * axes[2].stride + c) as isize
                                                - axes[2].pad_begin as isize;
                                            if pz < 0
                                                || py < 0
                                                || px < 0
                                                || pz >= o[0] as isize
                                                || py >= o[1] as isize
                                                || px >= o[2] as isize
                                            {
                                                continue;
                                            }
                                            let wv = w
                                                [(((ci * cout + co) * kd + a) * kh + bb) * kw + c]
                                                as f64;
                                            out[(((b * cout + co) * o[0] + pz as usize) * o[1]
                                                + py as usize)
                                                * o[2]
                                                + px as usize] += v * wv;
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        let plane = o[0] * o[1] * o[2];
        let res = out
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let v = v + bias.map_or(0.0, |b| b[(i / plane) % cout] as f64);
                (if relu { v.max(0.0) } else { v }) as f32
            })
            .collect();
        (res, [n, cout, o[0], o[1], o[2]])
    }

    fn axis(kernel: usize, stride: usize, pad: usize, output_padding: usize) -> Axis {
        Axis {
            kernel,
            stride,
            pad_begin: pad,
            pad_end: pad,
            output_padding,
        }
    }

    fn check(xs: [usize; 5], cout: usize, axes: [Axis; 3], bias: bool, relu: bool, threads: usize) {
        let x = values(xs.iter().product(), 1);
        let [kd, kh, kw] = axes.map(|a| a.kernel);
        let w = values(xs[1] * cout * kd * kh * kw, 2);
        let b = values(cout, 3);
        let b = bias.then_some(b.as_slice());
        let (want, os) = oracle(xs, &x, &w, cout, axes, b, relu);
        let conv = ConvTranspose3d::new(&w, xs[1], cout, axes, b, relu).unwrap();
        assert_eq!(conv.output_shape(xs).unwrap(), os);
        let mut got = vec![f32::NAN; want.len()];
        conv.run(xs, &x, &mut got, Threads(threads)).unwrap();
        let scale = want.iter().fold(1f32, |m, v| m.max(v.abs()));
        let tol = 1e-5 * scale * ((xs[1] * kd * kh * kw) as f32).sqrt();
        let err = got
            .iter()
            .zip(&want)
            .fold(0f32, |m, (g, w)| m.max((g - w).abs()));
        assert!(err <= tol, "{xs:?} {axes:?}: max err {err} > {tol}");
    }

    #[test]
    fn network_shapes() {
        // PSMNet/GCNet: k 3, s 2, p 1, output padding 1; GANet: k (3, 4, 4), s 2, p 1.
        check([1, 8, 3, 4, 5], 4, [axis(3, 2, 1, 1); 3], true, false, 2);
        check(
            [1, 8, 3, 4, 5],
            4,
            [axis(3, 2, 1, 0), axis(4, 2, 1, 0), axis(4, 2, 1, 0)],
            true,
            true,
            2,
        );
    }

    #[test]
    fn odd_sizes_batches_and_no_bias() {
        check([2, 3, 1, 2, 7], 5, [axis(3, 2, 1, 1); 3], false, false, 1);
        check(
            [2, 3, 5, 1, 3],
            2,
            [axis(4, 2, 1, 0), axis(3, 2, 1, 1), axis(3, 2, 1, 0)],
            false,
            true,
            2,
        );
    }

    #[test]
    fn rows_split_into_several_blocks() {
        // 9 input rows: 9 (or 10) output rows per y phase, three blocks of ROWS
        check([1, 3, 2, 9, 4], 2, [axis(3, 2, 1, 1); 3], true, true, 2);
        check(
            [1, 2, 2, 11, 3],
            3,
            [axis(3, 2, 1, 0), axis(4, 2, 1, 0), axis(4, 2, 1, 0)],
            false,
            false,
            1,
        );
    }

    #[test]
    fn other_strides_and_paddings() {
        check(
            [1, 2, 3, 3, 4],
            3,
            [axis(2, 2, 0, 0), axis(3, 1, 1, 0), axis(5, 3, 2, 1)],
            true,
            false,
            2,
        );
        // stride above the kernel: phases without taps get the bias alone
        check(
            [1, 2, 2, 3, 2],
            2,
            [axis(1, 3, 0, 0), axis(2, 3, 0, 2), axis(3, 2, 0, 0)],
            true,
            false,
            1,
        );
    }

    #[test]
    fn threads_do_not_change_the_result() {
        let xs = [1, 4, 3, 5, 6];
        let axes = [axis(3, 2, 1, 1); 3];
        let x = values(xs.iter().product(), 4);
        let w = values(4 * 3 * 27, 5);
        let conv = ConvTranspose3d::new(&w, 4, 3, axes, None, false).unwrap();
        let os = conv.output_shape(xs).unwrap();
        let mut a = vec![0.0; os.iter().product()];
        let mut b = a.clone();
        conv.run(xs, &x, &mut a, Threads(1)).unwrap();
        conv.run(xs, &x, &mut b, Threads(2)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_sizes_are_errors_naming_the_input() {
        let axes = [axis(3, 2, 1, 1); 3];
        let e = ConvTranspose3d::new(&[0.0; 10], 2, 2, axes, None, false).unwrap_err();
        assert!(e.to_string().contains("input W"), "{e}");
        let e = ConvTranspose3d::new(&[0.0; 108], 2, 2, axes, Some(&[0.0; 3]), false).unwrap_err();
        assert!(e.to_string().contains("input B"), "{e}");
        let conv = ConvTranspose3d::new(&[0.0; 108], 2, 2, axes, None, false).unwrap();
        let mut out = vec![0.0; 2 * 4 * 4 * 4];
        let e = conv
            .run([1, 3, 2, 2, 2], &[0.0; 24], &mut out, Threads(1))
            .unwrap_err();
        assert!(e.to_string().contains("input X"), "{e}");
        let e = conv
            .run([1, 2, 2, 2, 2], &[0.0; 16], &mut out[..5], Threads(1))
            .unwrap_err();
        assert!(e.to_string().contains("(output)"), "{e}");
        let e = conv
            .run([1, 2, 2, 2, 2], &[0.0; 15], &mut out, Threads(1))
            .unwrap_err();
        assert!(e.to_string().contains("input X"), "{e}");
    }
}
