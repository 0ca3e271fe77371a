//! The dispnetc backbone and its filter variants (not built yet).

use crate::builder::{BuildError, BuildResult, Builder};
use crate::ir::ValueId;
use crate::zoo::{Filter, Settings};

/// Build the eval graph; returns the disparity [N,H,W].
pub fn build(_b: &mut Builder, _left: ValueId, _right: ValueId, filter: Filter, _s: &Settings) -> BuildResult<ValueId> {
    Err(BuildError::new("dispnetc", format!("the dispnetc backbone (filter {}) is not implemented yet", filter.name())))
}
