//! tract's symbolic dimension as a [`dafc_ops::DimLike`], so that the op contract's shape
//! inference runs unchanged on symbolic H and W.
//!
//! A newtype, because the orphan rule forbids implementing a `dafc-ops` trait for a tract type
//! in this crate.

use std::fmt;
use tract_onnx::prelude::TDim;

/// A [`TDim`] seen through [`dafc_ops::DimLike`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TractDim(pub TDim);

impl fmt::Display for TractDim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl dafc_ops::DimLike for TractDim {
    fn known(n: usize) -> Self {
        TractDim(TDim::from(n))
    }

    fn as_known(&self) -> Option<usize> {
        // Only a plain value is known; any expression with a symbol is left to the run-time check.
        self.0.as_i64().and_then(|v| usize::try_from(v).ok())
    }

    fn times(&self, k: usize) -> Self {
        TractDim(self.0.clone() * k as i64)
    }
}

/// Wrap tract dims for the op contract.
pub fn wrap(dims: &[TDim]) -> Vec<TractDim> {
    dims.iter().cloned().map(TractDim).collect()
}

/// Unwrap the contract's answer back into tract dims.
pub fn unwrap(dims: Vec<TractDim>) -> Vec<TDim> {
    dims.into_iter().map(|d| d.0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use dafc_ops::DimLike;

    #[test]
    fn known_and_symbolic_dims() {
        let scope = tract_onnx::prelude::SymbolScope::default();
        let h = TractDim(scope.sym("H").into());
        assert_eq!(h.as_known(), None);
        assert_eq!(TractDim::known(7).as_known(), Some(7));
        assert_eq!(TractDim::known(3).times(2).as_known(), Some(6));
        assert_eq!(h.times(2).to_string(), "2*H");
    }
}
