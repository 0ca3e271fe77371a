//! Dimensions for shape inference: concrete (`usize`) or symbolic ([`Dim`], or a runtime's own
//! dimension type through [`DimLike`]).

use std::fmt;

/// What shape inference needs of a dimension.
///
/// Output dimensions of our ops are always either an input dimension, a constant from an
/// attribute, or a small multiple of an input dimension, so three operations suffice.
pub trait DimLike: Clone + fmt::Display {
    fn known(n: usize) -> Self;
    /// The value, if the dimension is not symbolic.
    fn as_known(&self) -> Option<usize>;
    /// `k · self` (the concat volume's 2C).
    fn times(&self, k: usize) -> Self;
}

impl DimLike for usize {
    fn known(n: usize) -> Self {
        n
    }
    fn as_known(&self) -> Option<usize> {
        Some(*self)
    }
    fn times(&self, k: usize) -> Self {
        self * k
    }
}

/// A dimension that is a number or a symbol (`H`, `W`, `2*C`...).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Dim {
    Known(usize),
    Symbol(String),
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Known(n) => write!(f, "{n}"),
            Dim::Symbol(s) => f.write_str(s),
        }
    }
}

impl DimLike for Dim {
    fn known(n: usize) -> Self {
        Dim::Known(n)
    }
    fn as_known(&self) -> Option<usize> {
        match self {
            Dim::Known(n) => Some(*n),
            Dim::Symbol(_) => None,
        }
    }
    fn times(&self, k: usize) -> Self {
        match self {
            Dim::Known(n) => Dim::Known(n * k),
            Dim::Symbol(s) => Dim::Symbol(format!("{k}*{s}")),
        }
    }
}

impl From<usize> for Dim {
    fn from(n: usize) -> Self {
        Dim::Known(n)
    }
}

impl From<&str> for Dim {
    fn from(s: &str) -> Self {
        Dim::Symbol(s.to_string())
    }
}

/// `[1,32,5,8,8]`-style text of a shape.
pub fn fmt_shape<D: fmt::Display>(shape: &[D]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    format!("[{}]", parts.join(","))
}

/// Two dimensions that must agree: an error only when both are known and differ.
/// (Symbolic dimensions that a runtime cannot compare are left to the run-time check.)
pub(crate) fn dims_agree<D: DimLike>(a: &D, b: &D) -> bool {
    match (a.as_known(), b.as_known()) {
        (Some(x), Some(y)) => x == y,
        _ => true,
    }
}
