//! A 3×3×3 convolution (stride 1, zero pad 1, dilation 1, group 1, NCDHW f32) by Winograd
//! F(2×2×2, 3×3×3): 64 products per 2×2×2 output tile and input/output channel pair instead of
//! 216, i.e. 3.375× fewer multiplications than a direct (im2col + GEMM) convolution.
//!
//! The weights are transformed once (`U = G g Gᵀ` on each axis, [`transform::weight_tile`]) and
//! packed for the micro-kernel ([`gemm::pack`]). A run then walks *blocks* of tiles — up to
//! `rows` tile rows of one tile plane, each up to `chunk` tiles long along x — sized so that the
//! block's transformed input V (64 points × cin × tiles) and products M (64 × cout × tiles) take
//! about [`grid::BLOCK_BYTES`]. Per block:
//! 1. input transform ([`transform::input_zy`], [`transform::input_x`]): per input channel and
//!    tile row, the 4×4×(2·tiles + 2) input patch is transformed on z and y while it is
//!    gathered (unit-stride rows along w) into a zero-padded scratch, then on x
//!    (deinterleaving even and odd samples), into `V[p][c][tile]`;
//! 2. 64 small GEMMs `M[p] = U[p] · V[p]` ([`gemm::block`]);
//! 3. output transform ([`transform::output_z`] into a scratch of 32 rows, then
//!    [`transform::output_yx`]: the y and x steps fused with bias and ReLU), written straight to
//!    the output, cropped at the edges (odd sizes compute a partial tile on zero padding).
//!
//! Neither V nor M ever exists for the whole tensor. Blocks are the parallel work items (their
//! buffers leased from a per-thread cache, `scratch.rs`); a block's arithmetic does not depend on which thread runs it, so every
//! thread count gives bit-identical results. Not bit-exact with a direct convolution: the
//! transforms round differently (error ~1e-6 · |values| · sqrt(27·cin), see the tests).

mod checks;
mod conv2d;
mod gemm;
mod grid;
mod parts;
mod scratch;
mod transform;
mod transform2d;

#[cfg(test)]
mod test_case;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_2d;

pub use conv2d::WinogradConv2d;

use super::pool::{self, SharedOut};
use super::{simd, Threads};
use dafc_ops::OpError;
use grid::{Block, Grid};
use parts::Parts;
use scratch::{Lease, Scratch};

const OP: &str = "WinogradConv3d";

/// A 3×3×3, stride 1, pad 1 convolution with its weights transformed and packed once.
#[derive(Debug, Clone)]
pub struct WinogradConv3d {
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

impl WinogradConv3d {
    /// `weights` in ONNX layout [cout, cin, 3, 3, 3]; `bias` [cout] or None; `relu`: apply
    /// max(0, ·) after the bias.
    pub fn new(
        weights: &[f32],
        cout: usize,
        cin: usize,
        bias: Option<&[f32]>,
        relu: bool,
    ) -> Result<Self, OpError> {
        checks::weights(OP, weights, cout, cin, 27, bias)?;
        let mut u = vec![0.0f32; cout * cin * 64];
        for (ut, g) in u.chunks_exact_mut(64).zip(weights.chunks_exact(27)) {
            ut.copy_from_slice(&transform::weight_tile(g));
        }
        Ok(WinogradConv3d {
            cin,
            cout,
            panels: cout.div_ceil(gemm::MR),
            u: gemm::pack(&u, cout, cin, 64),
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

    /// x: [n, cin, d, h, w] → out: [n, cout, d, h, w] (stride 1, zero pad 1, dilation 1,
    /// group 1). Every element of `out` is written.
    pub fn run(
        &self,
        x_shape: [usize; 5],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        self.run_with(x_shape, x, out, threads, simd::avx2_fma())
    }

    /// [`WinogradConv3d::run`] with the instruction set chosen by the caller (`avx` is only
    /// honoured where AVX2+FMA exist): the tests compare both paths without the global
    /// [`simd::force_scalar`] switch, which other tests running in parallel would see.
    pub(crate) fn run_with(
        &self,
        x_shape: [usize; 5],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        self.run_parts_with(x_shape, &[(x, self.cin)], out, threads, avx)
    }

    /// [`WinogradConv3d::run`] of the channel concatenation of `parts` ((data, channels) in
    /// channel order, each [n, channels, d, h, w]), read in place; `x_shape` is the shape of
    /// the concatenation.
    pub fn run_parts(
        &self,
        x_shape: [usize; 5],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        self.run_parts_with(x_shape, parts, out, threads, simd::avx2_fma())
    }

    pub(crate) fn run_parts_with(
        &self,
        x_shape: [usize; 5],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        let avx = avx && simd::avx2_fma();
        let [n, _, d, h, w] = x_shape;
        let xlen = parts.iter().map(|p| p.0.len()).sum();
        checks::run_args(OP, &x_shape, self.cin, self.cout, xlen, out.len())?;
        let x = Parts::new(OP, parts, n, d * h * w, self.cin)?;
        if out.is_empty() {
            return Ok(());
        }
        let cout_pad = self.panels * gemm::MR;
        let grid = Grid::new(d, h, w, self.cin, cout_pad, 64);
        let (lanes, lp) = (grid.max_lanes(), grid.max_lp());
        let shared = SharedOut::new(out);
        pool::for_each_index(
            threads,
            n * grid.items_per_image(),
            || {
                Lease::new([
                    64 * self.cin * lanes,
                    64 * cout_pad * lanes,
                    16 * (2 * lp + 2),
                    2 * lp + 2,
                    32 * lp,
                    // no q rows: the y step feeds the x step in registers (`output_yx`)
                    0,
                ])
            },
            |s, item| {
                let s: &mut Scratch = s;
                let b = grid.block(item);
                self.input_block(&grid, &b, &x, s, avx);
                let ts = b.rows * b.lp;
                let (cin, cout, panels) = (self.cin, self.cout, self.panels);
                gemm::block(64, &self.u, cin, cout, panels, &s.v, &mut s.m, ts, avx);
                self.output_block(&grid, &b, s, &shared, avx);
            },
        );
        Ok(())
    }

    /// The transforms call small helpers per row; compiling the whole block loop with AVX2
    /// enabled lets them inline (a `target_feature` function cannot inline into a caller
    /// without it).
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
        let (d, h, w) = (g.d, g.h, g.w);
        let (lp, ts) = (b.lp, b.rows * b.lp);
        let pw = 2 * lp + 2;
        // The patch's sample k is at x = 2·tx0 − 1 + k; the valid ones are 0 ≤ x < w.
        let k0 = usize::from(b.tx0 == 0);
        let k1 = pw.min(w + 1 - 2 * b.tx0);
        for c in 0..self.cin {
            let xc = x.channel(b.ni, c);
            for r in 0..b.rows {
                let ty = b.ty0 + r;
                // Patch row (pz·4 + py) = Bᵀ along z and y of the 4×4 input rows
                // (z, y) = (2·tz − 1 + iz, 2·ty − 1 + iy), a zero row outside the volume.
                let n = k1 - k0;
                let row = |iy: usize, iz: usize| {
                    let y = (2 * ty + iy).wrapping_sub(1);
                    let z = (2 * b.tz + iz).wrapping_sub(1);
                    if y < h && z < d {
                        &xc[(z * h + y) * w + 2 * b.tx0 + k0 - 1..][..n]
                    } else {
                        &s.zero[..n]
                    }
                };
                let src = [0, 1, 2, 3].map(|iy| [row(iy, 0), row(iy, 1), row(iy, 2), row(iy, 3)]);
                transform::input_zy(src, &mut s.patch, pw, k0, k1, avx);
                for zy in 0..16 {
                    let start = [0, 1, 2, 3].map(|px| ((zy * 4 + px) * self.cin + c) * ts + r * lp);
                    let v = transform::rows4(&mut s.v, start, lp);
                    transform::input_x(&s.patch[zy * pw..(zy + 1) * pw], v, lp, avx);
                }
            }
        }
    }

    /// The output transform of every (output channel, tile row) of the block, into `out`.
    #[inline(always)]
    fn output_block_impl(&self, g: &Grid, b: &Block, s: &mut Scratch, out: &SharedOut, avx: bool) {
        let (d, h, w) = (g.d, g.h, g.w);
        let (lp, ts) = (b.lp, b.rows * b.lp);
        let pstride = self.panels * gemm::MR * ts;
        let (x0, len) = (2 * b.tx0, (2 * b.len).min(w - 2 * b.tx0));
        for o in 0..self.cout {
            for r in 0..b.rows {
                let y = 2 * (b.ty0 + r);
                let m = &s.m[o * ts + r * lp..];
                transform::output_z(m, pstride, lp, &mut s.tmp, avx);
                for oz in 0..2 {
                    let z = 2 * b.tz + oz;
                    if z >= d {
                        continue;
                    }
                    let at = (((b.ni * self.cout + o) * d + z) * h + y) * w + x0;
                    // SAFETY: output voxels (o, z, y or y + 1, x0 .. x0 + len) of batch item ni
                    // belong to this block's tiles only; blocks partition the tiles, so no
                    // other window overlaps, the two rows are disjoint, and the windows die
                    // before `run_with` returns.
                    let (o0, o1) = unsafe {
                        let o1 = (y + 1 < h).then(|| out.slice(at + w, len));
                        (out.slice(at, len), o1)
                    };
                    let t = &s.tmp[oz * 16 * lp..];
                    transform::output_yx(t, lp, o0, o1, self.bias[o], self.relu, avx);
                }
            }
        }
    }
}
