//! The block grid of a run: which tiles each parallel work item (a *block*) covers, sized so
//! that its V and M scratch take about [`BLOCK_BYTES`].

/// Scratch for V and M of one block. Measured (one thread, 32→32 and 64→64 layers): the GEMM
/// runs at ~42 GFLOP/s from 512 KB up, but the transforms get cheaper up to 2 MB and beyond,
/// because a block's rows get longer (one tile row of 64–88 tiles instead of chunks of 8–32) and
/// the per-row costs (16 patch rows, their zero edges, the calls) are amortised; V and M then
/// live in L3 (8 MB) rather than L2, which the transforms stream through once.
pub(super) const BLOCK_BYTES: usize = 2 << 20;

/// Where one block lies: tile plane `tz` of batch item `ni`, tile rows `ty0 .. ty0 + rows`,
/// tiles `tx0 .. tx0 + len` of each row; a row takes `lp` (len rounded up to 8) lanes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Block {
    pub(super) ni: usize,
    pub(super) tz: usize,
    pub(super) ty0: usize,
    pub(super) rows: usize,
    pub(super) tx0: usize,
    pub(super) len: usize,
    pub(super) lp: usize,
}

/// The block grid of one run.
#[derive(Debug, Clone, Copy)]
pub(super) struct Grid {
    pub(super) d: usize,
    pub(super) h: usize,
    pub(super) w: usize,
    pub(super) td: usize,
    pub(super) th: usize,
    pub(super) tw: usize,
    /// tile rows per block
    pub(super) rows: usize,
    /// tiles per block row (the last chunk of a row may be shorter)
    pub(super) chunk: usize,
    pub(super) chunks: usize,
    pub(super) groups: usize,
}

impl Grid {
    /// `points` transform points per tile (64 in 3-D; 16 in 2-D, called with `d = 1`).
    pub(super) fn new(
        d: usize,
        h: usize,
        w: usize,
        cin: usize,
        cout_pad: usize,
        points: usize,
    ) -> Self {
        let (td, th, tw) = (d.div_ceil(2), h.div_ceil(2), w.div_ceil(2));
        let target = (BLOCK_BYTES / (points * 4 * (cin + cout_pad))).clamp(8, 512);
        let full = tw.next_multiple_of(8);
        let (rows, chunk) = if full >= target {
            let chunks = tw.div_ceil(target);
            (1, tw.div_ceil(chunks).next_multiple_of(8))
        } else {
            ((target / full).clamp(1, th), tw)
        };
        Grid {
            d,
            h,
            w,
            td,
            th,
            tw,
            rows,
            chunk,
            chunks: tw.div_ceil(chunk),
            groups: th.div_ceil(rows),
        }
    }

    pub(super) fn items_per_image(&self) -> usize {
        self.td * self.groups * self.chunks
    }

    /// Lanes of the largest block.
    pub(super) fn max_lanes(&self) -> usize {
        self.rows * self.max_lp()
    }

    pub(super) fn max_lp(&self) -> usize {
        self.chunk.min(self.tw).next_multiple_of(8)
    }

    pub(super) fn block(&self, item: usize) -> Block {
        let per = self.items_per_image();
        let (ni, rest) = (item / per, item % per);
        let (tz, rest) = (
            rest / (self.groups * self.chunks),
            rest % (self.groups * self.chunks),
        );
        let (g, ch) = (rest / self.chunks, rest % self.chunks);
        let (ty0, tx0) = (g * self.rows, ch * self.chunk);
        let len = self.chunk.min(self.tw - tx0);
        Block {
            ni,
            tz,
            ty0,
            rows: self.rows.min(self.th - ty0),
            tx0,
            len,
            lp: len.next_multiple_of(8),
        }
    }
}
