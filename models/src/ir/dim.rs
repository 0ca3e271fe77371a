//! Dimensions of IR values: a number, or a rational multiple of a symbolic input size.
//!
//! A `--dynamic` export leaves N, H and W of the stereo inputs symbolic. Every inner size of the
//! networks is then `H·num/den` (the backbones' size rules — multiples of 64 or 48 — make every
//! stride divide exactly, and the runtime checks that rule), so this small algebra is all that
//! shape inference needs.

use std::fmt;

/// A symbolic input size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Symbol {
    N,
    H,
    W,
}

impl Symbol {
    pub fn name(self) -> &'static str {
        match self {
            Symbol::N => "N",
            Symbol::H => "H",
            Symbol::W => "W",
        }
    }
}

/// A dimension: `Known(n)` or `sym·num/den` (kept in lowest terms, `den > 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dim {
    Known(usize),
    Scaled { sym: Symbol, num: usize, den: usize },
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

impl Dim {
    pub fn sym(sym: Symbol) -> Dim {
        Dim::Scaled {
            sym,
            num: 1,
            den: 1,
        }
    }

    fn scaled(sym: Symbol, num: usize, den: usize) -> Dim {
        let g = gcd(num, den).max(1);
        Dim::Scaled {
            sym,
            num: num / g,
            den: den / g,
        }
    }

    pub fn known(&self) -> Option<usize> {
        match *self {
            Dim::Known(n) => Some(n),
            Dim::Scaled { .. } => None,
        }
    }

    /// `self · k`.
    #[allow(clippy::should_implement_trait)] // by a usize, not Dim·Dim: not std::ops::Mul's shape
    pub fn mul(self, k: usize) -> Dim {
        match self {
            Dim::Known(n) => Dim::Known(n * k),
            Dim::Scaled { sym, num, den } => Dim::scaled(sym, num * k, den),
        }
    }

    /// `self / k`, exact for symbolic dims (the size rule guarantees divisibility), floor for numbers.
    #[allow(clippy::should_implement_trait)] // floor on numbers, exact on symbols: not plain division
    pub fn div(self, k: usize) -> Dim {
        match self {
            Dim::Known(n) => Dim::Known(n / k),
            Dim::Scaled { sym, num, den } => Dim::scaled(sym, num, den * k),
        }
    }

    /// The output length of a strided window op (conv, pool) over this length.
    /// Symbolic lengths are assumed divisible by the stride; `None` if the op is not a plain
    /// `len/stride` (or `len·stride` for transposed) map on symbolic lengths.
    pub fn window_out(
        self,
        k: usize,
        stride: usize,
        pad_total: usize,
        dilation: usize,
    ) -> Option<Dim> {
        let span = dilation * (k - 1) + 1;
        match self {
            Dim::Known(n) => (n + pad_total)
                .checked_sub(span)
                .map(|v| Dim::Known(v / stride + 1)),
            Dim::Scaled { .. } => {
                // out = (L + pad − span)/s + 1 = L/s  iff  −s ≤ pad − span < 0  (L divisible by s)
                let excess = pad_total as isize - span as isize;
                (excess < 0 && excess >= -(stride as isize)).then(|| self.div(stride))
            }
        }
    }

    /// The output length of a transposed conv: `(L−1)·s − pad_total + dil·(k−1) + out_pad + 1`.
    pub fn transposed_out(
        self,
        k: usize,
        stride: usize,
        pad_total: usize,
        dilation: usize,
        out_pad: usize,
    ) -> Option<Dim> {
        match self {
            Dim::Known(n) => ((n - 1) * stride + dilation * (k - 1) + out_pad + 1)
                .checked_sub(pad_total)
                .map(Dim::Known),
            Dim::Scaled { .. } => {
                // = L·s  iff  dil·(k−1) + out_pad + 1 − pad_total − s == 0
                let rest = (dilation * (k - 1) + out_pad + 1) as isize
                    - pad_total as isize
                    - stride as isize;
                (rest == 0).then(|| self.mul(stride))
            }
        }
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Dim::Known(n) => write!(f, "{n}"),
            Dim::Scaled {
                sym,
                num: 1,
                den: 1,
            } => f.write_str(sym.name()),
            Dim::Scaled { sym, num, den: 1 } => write!(f, "{num}*{}", sym.name()),
            Dim::Scaled { sym, num: 1, den } => write!(f, "{}/{den}", sym.name()),
            Dim::Scaled { sym, num, den } => write!(f, "{num}*{}/{den}", sym.name()),
        }
    }
}

impl dafc_ops::DimLike for Dim {
    fn known(n: usize) -> Self {
        Dim::Known(n)
    }
    fn as_known(&self) -> Option<usize> {
        Dim::known(self)
    }
    fn times(&self, k: usize) -> Self {
        self.mul(k)
    }
}

impl From<usize> for Dim {
    fn from(n: usize) -> Self {
        Dim::Known(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbolic_arithmetic() {
        let h = Dim::sym(Symbol::H);
        assert_eq!(h.div(4).to_string(), "H/4");
        assert_eq!(h.div(4).mul(8).to_string(), "2*H");
        assert_eq!(h.window_out(3, 2, 2, 1), Some(h.div(2)));
        assert_eq!(h.window_out(3, 1, 2, 1), Some(h));
        assert_eq!(h.window_out(5, 3, 4, 1), Some(h.div(3)));
        assert_eq!(h.window_out(3, 1, 0, 1), None);
        assert_eq!(h.div(2).transposed_out(4, 2, 2, 1, 0), Some(h));
        assert_eq!(h.div(2).transposed_out(3, 2, 2, 1, 1), Some(h));
        assert_eq!(Dim::Known(10).window_out(3, 2, 2, 1), Some(Dim::Known(5)));
        assert_eq!(
            Dim::Known(5).transposed_out(3, 2, 2, 1, 1),
            Some(Dim::Known(10))
        );
    }
}
