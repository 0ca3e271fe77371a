//! Tiny roofline probe for this machine (not a workspace member; the kernel benchmarks also
//! include this file to measure the roofline in the same run).
//! Build: `rustc -O roofline.rs && ./roofline` (the FMA loops enable AVX2/FMA themselves).
//! - STREAM triad `a = b + s*c` on 2 threads over 3×64 MiB arrays (counts 3 streams, 12 B/element;
//!   write-allocate traffic is NOT counted, as in STREAM);
//! - FMA peak: 2 threads × independent chains of 8-wide FMAs (2 flops per lane), best of 5;
//! - mul+add peak: the same with separate vmulps/vaddps (the SGA/LGA bit-exact kernels' bound);
//! - streaming write: 2 threads filling 96 MiB with non-temporal stores (the bound of a kernel
//!   that only writes a volume far larger than the caches, as the concat cost volume does).
use std::time::Instant;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_loop(iters: usize, sep: bool) -> f32 {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_set1_ps(0.0); 12];
    let a = _mm256_set1_ps(0.999_999);
    let b = _mm256_set1_ps(1e-7);
    for _ in 0..iters {
        for v in acc.iter_mut() {
            *v = if sep {
                _mm256_add_ps(_mm256_mul_ps(*v, a), b)
            } else {
                _mm256_fmadd_ps(*v, a, b)
            };
        }
    }
    let mut s = 0.0;
    for v in acc {
        let mut t = [0f32; 8];
        _mm256_storeu_ps(t.as_mut_ptr(), v);
        s += t.iter().sum::<f32>();
    }
    s
}

/// GFLOP/s of `threads` threads running FMA (`sep = false`) or separate mul+add chains
/// (NaN without AVX2+FMA): the best of 5 rounds (tens of ms each), as the bandwidth probes
/// keep their best of 10: one run caught by a neighbour's burst had put the FMA peak at half
/// its value.
pub fn flops(threads: usize, sep: bool) -> f64 {
    (0..5).map(|_| flops_once(threads, sep)).fold(0.0, f64::max)
}

/// One round of [`flops`] (NaN without AVX2+FMA).
pub fn flops_once(threads: usize, sep: bool) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return f64::NAN;
        }
        let iters = 200_000_000 / 12;
        let t = Instant::now();
        // SAFETY: AVX2 and FMA were detected above.
        let hs: Vec<_> = (0..threads)
            .map(|_| std::thread::spawn(move || unsafe { fma_loop(iters, sep) }))
            .collect();
        let s: f32 = hs.into_iter().map(|h| h.join().unwrap()).sum();
        let dt = t.elapsed().as_secs_f64();
        std::hint::black_box(s);
        // per iteration: 12 vectors × 8 lanes × 2 flops (mul + add, fused or not)
        (threads * iters * 12 * 8 * 2) as f64 / dt / 1e9
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (threads, sep);
        f64::NAN
    }
}

/// Best-of-10 STREAM-triad GB/s on `threads` threads.
pub fn triad(threads: usize) -> f64 {
    let mut arrays = Triad::new();
    (0..10).map(|_| arrays.once(threads)).fold(0.0, f64::max)
}

/// The triad's three 64 MiB arrays, kept for repeated single rounds.
pub struct Triad {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl Default for Triad {
    fn default() -> Self {
        Self::new()
    }
}

impl Triad {
    pub fn new() -> Self {
        let n = 16 << 20; // 16 Mi floats = 64 MiB per array
        Triad {
            a: vec![0f32; n],
            b: vec![1f32; n],
            c: vec![2f32; n],
        }
    }

    /// One round: GB/s of `a = b + 3c` on `threads` threads.
    pub fn once(&mut self, threads: usize) -> f64 {
        let n = self.a.len();
        let chunk = n / threads;
        let t = Instant::now();
        std::thread::scope(|s| {
            for ((a, b), c) in (self.a.chunks_mut(chunk))
                .zip(self.b.chunks(chunk))
                .zip(self.c.chunks(chunk))
            {
                s.spawn(move || {
                    for i in 0..a.len() {
                        a[i] = b[i] + 3.0 * c[i];
                    }
                });
            }
        });
        let dt = t.elapsed().as_secs_f64();
        std::hint::black_box(&self.a);
        (n * 12) as f64 / dt / 1e9
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn stream_fill(a: &mut [f32]) {
    use std::arch::x86_64::*;
    let p = a.as_mut_ptr();
    let head = p.align_offset(32).min(a.len());
    let body = (a.len() - head) / 8 * 8;
    let v = _mm256_set1_ps(1.0);
    for i in (head..head + body).step_by(8) {
        _mm256_stream_ps(p.add(i), v);
    }
    _mm_sfence();
    a[..head].fill(1.0);
    a[head + body..].fill(1.0);
}

/// Best-of-10 GB/s of `threads` threads writing 96 MiB with streaming (non-temporal) stores
/// (plain stores without AVX).
pub fn stream_write(threads: usize) -> f64 {
    let mut array = StreamWrite::new();
    (0..10).map(|_| array.once(threads)).fold(0.0, f64::max)
}

/// The streaming-write probe's 96 MiB, kept for repeated single rounds.
pub struct StreamWrite(Vec<f32>);

impl Default for StreamWrite {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamWrite {
    pub fn new() -> Self {
        // written once first: fresh zero pages would make the first pass a page-fault benchmark
        StreamWrite(vec![0.5f32; 24 << 20])
    }

    /// One round: GB/s of `threads` threads filling the array.
    pub fn once(&mut self, threads: usize) -> f64 {
        let n = self.0.len();
        let chunk = n / threads;
        let t = Instant::now();
        std::thread::scope(|s| {
            for a in self.0.chunks_mut(chunk) {
                s.spawn(move || {
                    #[cfg(target_arch = "x86_64")]
                    if is_x86_feature_detected!("avx") {
                        // SAFETY: AVX was detected.
                        unsafe { stream_fill(a) };
                        return;
                    }
                    a.fill(1.0);
                });
            }
        });
        let gbs = (n * 4) as f64 / t.elapsed().as_secs_f64() / 1e9;
        std::hint::black_box(&self.0);
        gbs
    }
}

#[allow(dead_code)]
fn main() {
    for th in [1, 2] {
        println!(
            "threads {th}: triad {:.1} GB/s, streaming write {:.1} GB/s, FMA peak {:.1} GFLOP/s, mul+add peak {:.1} GFLOP/s",
            triad(th),
            stream_write(th),
            flops(th, false),
            flops(th, true)
        );
    }
}
