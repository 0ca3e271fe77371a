//! Graph passes run after weights are bound and before lowering.
//!
//! - [`bn_fold`]: fold eval BatchNorm into the preceding Conv/ConvTranspose.
//! - [`prune`]: drop nodes, parameters and constants that no output depends on.
//!
//! What is unused in eval (training heads, unused guidance branches) is never built by the
//! networks in the first place; its parameters are declared but carry no value, so binding
//! accepts them and lowering leaves them out.

pub mod bn_fold;
pub mod prune;
