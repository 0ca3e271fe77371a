//! Strict readers and writers for the files dafc handles.
//!
//! Every reader checks the sizes a file claims against the bytes it actually has before it
//! allocates anything, and returns a [`FormatError`] that names the file and the problem.
//! None of them panics on bad bytes.

pub mod error;
pub mod npy;

pub use error::FormatError;
