//! A 3×3 convolution (stride 1, zero pad 1, dilation 1, group 1, NCHW f32) by Winograd
//! F(2×2, 3×3): 16 products per 2×2 output tile and input/output channel pair instead of 36,
//! i.e. 2.25× fewer multiplications than a direct convolution.
//!
//! The same scheme as the 3-D kernel (see the module doc of [`super`]) with one axis less:
//! blocks of up to `rows` tile rows × `chunk` tiles ([`Grid`] with depth 1), per block
//! 1. input transform: per input channel and tile row, the 4 input rows of the 4×(2·tiles + 2)
//!    patch are transformed on y while they are gathered into a zero-padded scratch
//!    ([`transform::input_z`]), then on x ([`transform::input_x`]) into `V[p][c][tile]`;
//! 2. 16 GEMMs `M[p] = U[p] · V[p]` ([`gemm::block`]);
//! 3. output transform ([`transform2d::output_y`], [`transform::output_x`]) with bias and ReLU,
//!    cropped at the edges.
//!
//! Every thread count gives bit-identical results (a block's arithmetic does not depend on the
//! thread running it); the error vs a direct convolution is ~1e-6 · |values| · sqrt(9·cin).

use super::grid::{Block, Grid};
use super::parts::Parts;
use super::scratch::{Lease, Scratch};
use super::{checks, gemm, transform, transform2d};
use crate::kernels::pool::{self, SharedOut};
use crate::kernels::{simd, Threads};
use dafc_ops::OpError;

const OP: &str = "WinogradConv2d";
/// Transform points per tile.
const POINTS: usize = 16;

/// A 3×3, stride 1, pad 1 convolution with its weights transformed and packed once.
#[derive(Debug, Clone)]
pub struct WinogradConv2d {
    cin: usize,
    cout: usize,
    /// cout panels of [`gemm::MR`] rows
    panels: usize,
    /// `U` packed by [`gemm::pack`]
    u: Vec<f32>,
    /// `[cout]`, zeros without a bias
    bias: Vec<f32>,
    relu: bool,
}

impl WinogradConv2d {
    /// `weights` in ONNX layout [cout, cin, 3, 3]; `bias` [cout] or None; `relu`: apply
    /// max(0, ·) after the bias.
    pub fn new(
        weights: &[f32],
        cout: usize,
        cin: usize,
        bias: Option<&[f32]>,
        relu: bool,
    ) -> Result<Self, OpError> {
        checks::weights(OP, weights, cout, cin, 9, bias)?;
        let mut u = vec![0.0f32; cout * cin * POINTS];
        for (ut, g) in u.chunks_exact_mut(POINTS).zip(weights.chunks_exact(9)) {
            ut.copy_from_slice(&transform2d::weight_tile(g));
        }
        Ok(WinogradConv2d {
            cin,
            cout,
            panels: cout.div_ceil(gemm::MR),
            u: gemm::pack(&u, cout, cin, POINTS),
            bias: bias.map_or_else(|| vec![0.0; cout], <[f32]>::to_vec),
            relu,
        })
    }

    pub fn cin(&self) -> usize {
        self.cin
    }

    pub fn cout(&self) -> usize {
        self.cout
    }

    /// x: [n, cin, h, w] → out: [n, cout, h, w] (stride 1, zero pad 1, dilation 1, group 1).
    /// Every element of `out` is written.
    pub fn run(
        &self,
        x_shape: [usize; 4],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        self.run_with(x_shape, x, out, threads, simd::avx2_fma())
    }

    /// [`WinogradConv2d::run`] with the instruction set chosen by the caller (`avx` is only
    /// honoured where AVX2+FMA exist), for the tests.
    pub(crate) fn run_with(
        &self,
        x_shape: [usize; 4],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        self.run_parts_with(x_shape, &[(x, self.cin)], out, threads, avx)
    }

    /// [`WinogradConv2d::run`] of the channel concatenation of `parts` ((data, channels) in
    /// channel order, each [n, channels, h, w]), read in place; `x_shape` is the shape of the
    /// concatenation.
    pub fn run_parts(
        &self,
        x_shape: [usize; 4],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        self.run_parts_with(x_shape, parts, out, threads, simd::avx2_fma())
    }

    pub(crate) fn run_parts_with(
        &self,
        x_shape: [usize; 4],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        let avx = avx && simd::avx2_fma();
        let [n, _, h, w] = x_shape;
        let xlen = parts.iter().map(|p| p.0.len()).sum();
        checks::run_args(OP, &x_shape, self.cin, self.cout, xlen, out.len())?;
        let x = Parts::new(OP, parts, n, h * w, self.cin)?;
        if out.is_empty() {
            return Ok(());
        }
        let cout_pad = self.panels * gemm::MR;
        let grid = Grid::new(1, h, w, self.cin, cout_pad, POINTS);
        let (lanes, lp) = (grid.max_lanes(), grid.max_lp());
        let shared = SharedOut::new(out);
        pool::for_each_index(
            threads,
            n * grid.items_per_image(),
            || {
                Lease::new([
                    POINTS * self.cin * lanes,
                    POINTS * cout_pad * lanes,
                    4 * (2 * lp + 2),
                    2 * lp + 2,
                    0,
                    8 * lp,
                ])
            },
            |s, item| {
                let s: &mut Scratch = s;
                let b = grid.block(item);
                self.input_block(&grid, &b, &x, s, avx);
                let ts = b.rows * b.lp;
                let (cin, cout, panels) = (self.cin, self.cout, self.panels);
                gemm::block(POINTS, &self.u, cin, cout, panels, &s.v, &mut s.m, ts, avx);
                self.output_block(&grid, &b, s, &shared, avx);
            },
        );
        Ok(())
    }

    /// Compiled with AVX2 enabled so the per-row helpers inline (as in the 3-D kernel).
    fn input_block(&self, g: &Grid, b: &Block, x: &Parts, s: &mut Scratch, avx: bool) {
        #[cfg(target_arch = "x86_64")]
        if avx {
            // SAFETY: `avx` is only true where AVX2+FMA were detected; the body is safe code.
            return unsafe { self.input_block_avx2(g, b, x, s) };
        }
        self.input_block_impl(g, b, x, s, avx);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn input_block_avx2(&self, g: &Grid, b: &Block, x: &Parts, s: &mut Scratch) {
        self.input_block_impl(g, b, x, s, true);
    }

    fn output_block(&self, g: &Grid, b: &Block, s: &mut Scratch, out: &SharedOut, avx: bool) {
        #[cfg(target_arch = "x86_64")]
        if avx {
            // SAFETY: as in `input_block`.
            return unsafe { self.output_block_avx2(g, b, s, out) };
        }
        self.output_block_impl(g, b, s, out, avx);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn output_block_avx2(&self, g: &Grid, b: &Block, s: &mut Scratch, out: &SharedOut) {
        self.output_block_impl(g, b, s, out, true);
    }

    /// `V[p][c][r·lp + j]` for every input channel c and tile (row r, tile j) of the block.
    #[inline(always)]
    fn input_block_impl(&self, g: &Grid, b: &Block, x: &Parts, s: &mut Scratch, avx: bool) {
        let (h, w) = (g.h, g.w);
        let (lp, ts) = (b.lp, b.rows * b.lp);
        let pw = 2 * lp + 2;
        // The patch's sample k is at x = 2·tx0 − 1 + k; the valid ones are 0 ≤ x < w.
        let k0 = usize::from(b.tx0 == 0);
        let k1 = pw.min(w + 1 - 2 * b.tx0);
        for c in 0..self.cin {
            let xc = x.channel(b.ni, c);
            for r in 0..b.rows {
                let ty = b.ty0 + r;
                // Patch row py = Bᵀ along y of the four input rows 2·ty − 1 + iy.
                let src = [0, 1, 2, 3].map(|iy| {
                    let y = (2 * ty + iy).wrapping_sub(1);
                    if y < h {
                        &xc[y * w + 2 * b.tx0 + k0 - 1..][..k1 - k0]
                    } else {
                        &s.zero[..k1 - k0]
                    }
                });
                let dst = transform::rows4(&mut s.patch, [0, pw, 2 * pw, 3 * pw], pw).map(|r| {
                    r[..k0].fill(0.0);
                    r[k1..].fill(0.0);
                    &mut r[k0..k1]
                });
                transform::input_z(src, dst, avx);
                for py in 0..4 {
                    let start = [0, 1, 2, 3].map(|px| ((py * 4 + px) * self.cin + c) * ts + r * lp);
                    let v = transform::rows4(&mut s.v, start, lp);
                    transform::input_x(&s.patch[py * pw..(py + 1) * pw], v, lp, avx);
                }
            }
        }
    }

    /// The output transform of every (output channel, tile row) of the block, into `out`.
    #[inline(always)]
    fn output_block_impl(&self, g: &Grid, b: &Block, s: &mut Scratch, out: &SharedOut, avx: bool) {
        let (h, w) = (g.h, g.w);
        let (lp, ts) = (b.lp, b.rows * b.lp);
        let pstride = self.panels * gemm::MR * ts;
        let (x0, len) = (2 * b.tx0, (2 * b.len).min(w - 2 * b.tx0));
        for o in 0..self.cout {
            for r in 0..b.rows {
                let m = &s.m[o * ts + r * lp..];
                transform2d::output_y(m, pstride, lp, &mut s.q, avx);
                for oy in 0..2 {
                    let y = 2 * (b.ty0 + r) + oy;
                    if y >= h {
                        continue;
                    }
                    let base = oy * 4 * lp;
                    let q = [0, 1, 2, 3].map(|px| &s.q[base + px * lp..base + (px + 1) * lp]);
                    let at = ((b.ni * self.cout + o) * h + y) * w + x0;
                    // SAFETY: output pixels (o, y, x0 .. x0 + len) of batch item ni belong to
                    // this block's tiles only; blocks partition the tiles, so no other window
                    // overlaps, and the window dies before `run_with` returns.
                    let dst = unsafe { out.slice(at, len) };
                    transform::output_x(q, dst, self.bias[o], self.relu, avx);
                }
            }
        }
    }
}
