//! Random cases of every op, covering every attribute value the schemas allow in practice,
//! border-heavy small sizes, 1×1 images, N = 2, 4-D and 5-D inputs.

use super::*;
use dafc_runtime::kernels::sga;

/// One generated case: the op, its inputs in schema order (None = absent optional input), the
/// required agreement and a label that reproduces it.
pub struct Case {
    pub op: DafOp,
    pub inputs: Vec<Option<Input>>,
    pub agreement: Agreement,
    pub label: String,
}

impl Case {
    pub fn check(&self) {
        let inputs: Vec<Option<&Input>> = self.inputs.iter().map(|i| i.as_ref()).collect();
        check(&self.op, &inputs, self.agreement, &self.label);
    }

    /// An SGA case under both plans for the down scan (`sga::Plan`), each forced.
    pub fn check_sga_plans(&self) {
        for plan in [sga::Plan::Stored, sga::Plan::Recomputed] {
            self.check_with(|v, out, threads| {
                let g = [1, 2, 3, 4].map(|i| v[i].expect("SGA has all inputs").data);
                let x = v[0].expect("SGA has all inputs");
                sga::run_planned(x.shape, x.data, g, out, threads, plan);
                Ok(())
            });
        }
    }

    /// [`Case::check`] of the optimized kernel as `run` calls it (see [`check_with`]).
    pub fn check_with(
        &self,
        run: impl Fn(&[Option<TensorView>], &mut [f32], Threads) -> Result<(), String>,
    ) {
        let inputs: Vec<Option<&Input>> = self.inputs.iter().map(|i| i.as_ref()).collect();
        check_with(&self.op, &inputs, self.agreement, &self.label, run);
    }
}

/// A spatial size: often tiny or odd, sometimes wide enough for several SIMD chunks.
fn size(rng: &mut Rng) -> (usize, usize) {
    match rng.range(0, 5) {
        0 => (1, 1),
        1 => (rng.range(1, 3), rng.range(1, 9)),
        2 => (rng.range(5, 13), rng.range(17, 41)),
        _ => (rng.range(2, 11), rng.range(2, 23)),
    }
}

pub fn sga(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let d = rng.pick(&[1, 2, 3, 7, 8, 9, 10, 11, 16, 17, 24, 48, 65]);
    sga_sized(rng, seed, d, h, w)
}

/// An SGA case of a given D, H, W (random N, C, data and weights).
pub fn sga_sized(rng: &mut Rng, seed: u64, d: usize, h: usize, w: usize) -> Case {
    let (n, c) = (rng.range(1, 2), rng.range(1, 3));
    let relu = rng.range(0, 1) == 1;
    let mut x = random(rng, &[n, c, d, h, w]);
    if relu {
        // non-negative with exact zeros: max-term ties
        x.1.iter_mut().for_each(|v| *v = v.max(0.0));
    }
    let mut inputs = vec![Some(x)];
    for _ in 0..4 {
        let mut g = random(rng, &[n, c, 5, h, w]);
        l1_normalise(&mut g.1, n * c, 5, h * w);
        inputs.push(Some(g));
    }
    Case {
        op: op("SemiGlobalAggregation", &AttrMap::new()),
        inputs,
        agreement: Agreement::Exact,
        label: format!("SGA seed {seed} n{n} c{c} d{d} {h}x{w} relu={relu}"),
    }
}

pub fn lga(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let d = rng.pick(&[1, 2, 3, 5, 9]);
    let (radius, iterations) = (rng.range(0, 2), rng.range(1, 3));
    lga_sized(rng, seed, d, h, w, radius, iterations)
}

pub fn lga_sized(
    rng: &mut Rng,
    seed: u64,
    d: usize,
    h: usize,
    w: usize,
    radius: usize,
    iterations: usize,
) -> Case {
    let n = rng.range(1, 2);
    let taps = 3 * (2 * radius + 1) * (2 * radius + 1);
    let mut x = random(rng, &[n, d, h, w]);
    let mut f = random(rng, &[n, taps, h, w]);
    let zeros = rng.range(0, 3) == 0;
    match rng.range(0, 2) {
        0 => f.1.iter_mut().for_each(|v| *v = v.abs() + 0.1), // mostly positive filters
        1 => f.1.iter_mut().for_each(|v| *v = -v.abs()),      // all negative: sums of −0
        _ => {}
    }
    if zeros {
        x.1.iter_mut().for_each(|v| *v = v.max(0.0)); // exact zeros, like probabilities
    }
    l1_normalise(&mut f.1, n, taps, h * w);
    Case {
        op: op(
            "LocalGuidedAggregation",
            &attrs(
                &[("radius", radius as i64), ("iterations", iterations as i64)],
                &[],
            ),
        ),
        inputs: vec![Some(x), Some(f)],
        agreement: Agreement::Exact,
        label: format!("LGA seed {seed} n{n} d{d} {h}x{w} r{radius} it{iterations} zeros={zeros}"),
    }
}

/// X [N,C,H,W] or [N,C,D,H,W].
fn filter_input(rng: &mut Rng, n: usize, c: usize, h: usize, w: usize) -> (Input, String) {
    if rng.range(0, 1) == 1 {
        let d = rng.range(1, 4);
        (random(rng, &[n, c, d, h, w]), format!("5-D d{d}"))
    } else {
        (random(rng, &[n, c, h, w]), "4-D".to_string())
    }
}

pub fn pac(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let (n, cin, cout, f) = (
        rng.range(1, 2),
        rng.range(1, 5),
        rng.range(1, 9),
        rng.range(1, 6),
    );
    let (k, dil) = (rng.pick(&[1, 3, 5, 7]), rng.range(1, 3));
    let (x, dims) = filter_input(rng, n, cin, h, w);
    let g = Input(vec![n, f, h, w], segments(rng, n, f, h, w, 0.6, 0.15));
    let wt = random(rng, &[cout, cin, k, k]);
    let b = (rng.range(0, 1) == 1).then(|| random(rng, &[cout]));
    let label = format!(
        "PAC seed {seed} n{n} cin{cin} cout{cout} f{f} {h}x{w} {dims} k{k} dil{dil} bias={}",
        b.is_some()
    );
    let mut a = vec![("kernel_size", k as i64), ("dilation", dil as i64)];
    if rng.range(0, 1) == 1 {
        a.push(("padding", (dil * (k - 1) / 2) as i64));
    }
    Case {
        op: op("PixelAdaptiveConv", &attrs(&a, &[])),
        inputs: vec![Some(x), Some(g), Some(wt), b],
        agreement: Agreement::Close,
        label,
    }
}

/// PAC at the sizes the blocked kernel splits: several output panels with a tail, rows wider
/// than one pixel block and not a multiple of the micro-tile, kernel rows above and below the
/// image.
pub fn pac_wide(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = (
        rng.range(1, 12),
        rng.pick(&[1, 7, 16, 47, 48, 49, 64, 97, 130]),
    );
    let (n, cin, cout, f) = (
        rng.range(1, 2),
        rng.range(1, 10),
        rng.range(1, 20),
        rng.range(1, 4),
    );
    let (k, dil) = (rng.pick(&[3, 5]), rng.range(1, 2));
    let (x, dims) = filter_input(rng, n, cin, h, w);
    let g = Input(vec![n, f, h, w], segments(rng, n, f, h, w, 0.6, 0.15));
    let wt = random(rng, &[cout, cin, k, k]);
    let b = (rng.range(0, 1) == 1).then(|| random(rng, &[cout]));
    let label = format!(
        "PAC-wide seed {seed} n{n} cin{cin} cout{cout} f{f} {h}x{w} {dims} k{k} dil{dil} bias={}",
        b.is_some()
    );
    let a = [("kernel_size", k as i64), ("dilation", dil as i64)];
    Case {
        op: op("PixelAdaptiveConv", &attrs(&a, &[])),
        inputs: vec![Some(x), Some(g), Some(wt), b],
        agreement: Agreement::Close,
        label,
    }
}

pub fn dfn(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let (n, c) = (rng.range(1, 2), rng.range(1, 6));
    let (k, dil) = (rng.pick(&[1, 3, 5, 7]), rng.range(1, 3));
    let (x, dims) = filter_input(rng, n, c, h, w);
    let filters = random(rng, &[n, k * k, h, w]);
    let bias = (rng.range(0, 1) == 1).then(|| random(rng, &[n, 1, h, w]));
    let label = format!(
        "DFN seed {seed} n{n} c{c} {h}x{w} {dims} k{k} dil{dil} bias={}",
        bias.is_some()
    );
    Case {
        op: op(
            "DynamicLocalFilter",
            &attrs(&[("kernel_size", k as i64), ("dilation", dil as i64)], &[]),
        ),
        inputs: vec![Some(x), Some(filters), bias],
        agreement: Agreement::Close,
        label,
    }
}

pub fn sabf(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let (n, c, f) = (rng.range(1, 2), rng.range(1, 6), rng.range(1, 8));
    let sigma_s = rng.pick(&[0.3f32, 0.5, 0.7, 1.0]);
    let sigma_r = rng.pick(&[0.1f32, 0.3]);
    let dil = rng.range(1, 3);
    let (x, dims) = filter_input(rng, n, c, h, w);
    let e = Input(vec![n, f, h, w], segments(rng, n, f, h, w, 0.05, 0.02));
    let label = format!(
        "SABF seed {seed} n{n} c{c} f{f} {h}x{w} {dims} sigma_s{sigma_s} sigma_r{sigma_r} dil{dil}"
    );
    Case {
        op: op(
            "SegAwareBilateralFilter",
            &attrs(
                &[("dilation", dil as i64)],
                &[("sigma_s", sigma_s), ("sigma_r", sigma_r)],
            ),
        ),
        inputs: vec![Some(x), Some(e)],
        agreement: Agreement::Close,
        label,
    }
}

pub fn corr1d(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let (n, c) = (rng.range(1, 2), rng.range(1, 20));
    let d = rng.range(1, w + 12); // often D > W
    let (l, r) = (random(rng, &[n, c, h, w]), random(rng, &[n, c, h, w]));
    Case {
        op: op("Correlation1D", &attrs(&[("max_disparity", d as i64)], &[])),
        inputs: vec![Some(l), Some(r)],
        agreement: Agreement::Close,
        label: format!("Corr1D seed {seed} n{n} c{c} {h}x{w} D{d}"),
    }
}

pub fn ccv(rng: &mut Rng, seed: u64) -> Case {
    let (h, w) = size(rng);
    let (n, c) = (rng.range(1, 2), rng.range(1, 4));
    let (d, mask) = (rng.range(1, w + 4), rng.range(0, 1));
    let (l, r) = (random(rng, &[n, c, h, w]), random(rng, &[n, c, h, w]));
    Case {
        op: op(
            "ConcatCostVolume",
            &attrs(
                &[("max_disparity", d as i64), ("mask_left", mask as i64)],
                &[],
            ),
        ),
        inputs: vec![Some(l), Some(r)],
        agreement: Agreement::Exact,
        label: format!("CCV seed {seed} n{n} c{c} {h}x{w} D{d} mask_left{mask}"),
    }
}

/// Every generator, with its op name.
/// A case generator: (rng, seed) → case.
pub type Generator = fn(&mut Rng, u64) -> Case;

pub const ALL: [(&str, Generator); 8] = [
    ("sga", sga),
    ("lga", lga),
    ("pac", pac),
    ("dfn", dfn),
    ("sabf", sabf),
    ("corr1d", corr1d),
    ("ccv", ccv),
    ("pac_wide", pac_wide),
];

/// Signed zeros for SGA: the max term's first-index rule takes the sign of a zero maximum from
/// the first plane that has one. With the guidance (1, ±0, ±0, ±0, ±0) every element is its
/// input plus signed zeros, so inputs of negative values and zeros of both signs give pixels
/// whose maxima are zeros of both signs in any plane (the first plane included, or not).
/// SGA cases at the edges of the bands of 8 rows (which the recomputed plan restarts at) and of
/// the blocks of 8 columns: one per (d, w, h) of the lists, in that order from `seed` on, every
/// case whose seed is a multiple of `poison_every` with a NaN or an infinity in its input.
pub fn sga_edge_cases(
    mut seed: u64,
    ds: &[usize],
    ws: &[usize],
    hs: &[usize],
    poison_every: u64,
) -> Vec<Case> {
    let mut out = Vec::new();
    for &d in ds {
        for &w in ws {
            for &h in hs {
                let mut rng = Rng::new(seed);
                let mut case = sga_sized(&mut rng, seed, d, h, w);
                if seed.is_multiple_of(poison_every) {
                    let v = &mut case.inputs[0].as_mut().expect("SGA has all inputs").1;
                    let at = rng.range(0, v.len() - 1);
                    v[at] = [f32::NAN, f32::INFINITY][rng.range(0, 1)];
                    case.label += " poisoned";
                }
                out.push(case);
                seed += 1;
            }
        }
    }
    out
}

pub fn sga_signed_zero_cases() -> Vec<Case> {
    let mut seed = 2100;
    let mut out = Vec::new();
    for d in [4, 7, 9, 17, 65] {
        for (h, w) in [(9, 16), (17, 9)] {
            let mut rng = Rng::new(seed);
            let mut case = sga_sized(&mut rng, seed, d, h, w);
            let zero = |rng: &mut Rng| if rng.range(0, 1) == 0 { 0.0 } else { -0.0 };
            let x = &mut case.inputs[0].as_mut().expect("SGA has all inputs").1;
            for e in x.iter_mut() {
                *e = match rng.range(0, 3) {
                    0 => -0.25 - rng.range(0, 8) as f32,
                    _ => zero(&mut rng),
                };
            }
            for k in 1..=4 {
                let g = &mut case.inputs[k].as_mut().expect("SGA has all inputs").1;
                for (i, e) in g.iter_mut().enumerate() {
                    // [N, C, 5, H, W]: plane j of the five is (i / (H·W)) mod 5
                    *e = if (i / (h * w)) % 5 == 0 {
                        1.0
                    } else {
                        zero(&mut rng)
                    };
                }
            }
            case.label += " signed zeros";
            out.push(case);
            seed += 1;
        }
    }
    out
}

/// SGA with a few NaNs and infinities in the input or the guidance, which spread along all
/// four scans, so that the max term and the combine meet every mix of NaN and finite values.
pub fn sga_poison_cases() -> Vec<Case> {
    let mut seed = 1700;
    let mut out = Vec::new();
    for d in [1, 7, 16, 17, 48] {
        for (h, w) in [(5, 9), (9, 16), (17, 32), (3, 40)] {
            for poison in 0..4 {
                let mut rng = Rng::new(seed);
                let mut case = sga_sized(&mut rng, seed, d, h, w);
                // poison 0, 1: the input; 2: a guidance; 3: both
                let targets: &[usize] = match poison {
                    0 | 1 => &[0],
                    2 => &[1 + rng.range(0, 3)],
                    _ => &[0, 1 + rng.range(0, 3)],
                };
                for &t in targets {
                    let v = &mut case.inputs[t].as_mut().expect("SGA has all inputs").1;
                    for k in 0..1 + rng.range(0, 2) {
                        let at = rng.range(0, v.len() - 1);
                        v[at] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][(k + poison) % 3];
                    }
                }
                case.label += &format!(" poison {poison}");
                out.push(case);
                seed += 1;
            }
        }
    }
    out
}

/// Run `count` random cases of generator `gen`, seeds `base..base+count`.
pub fn run_many(gen: Generator, base: u64, count: u64) {
    for seed in base..base + count {
        let mut rng = Rng::new(seed);
        gen(&mut rng, seed).check();
    }
}
