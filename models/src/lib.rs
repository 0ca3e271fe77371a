//! # dafc-models
//!
//! The graph IR ([`ir`]), the builder that networks are written in ([`builder`]), and the
//! DAFStereoNets zoo: four backbones, four filters, 19 variants, with the reference's own
//! parameter names.
//!
//! This crate knows nothing of protobuf or of weight files: a [`ir::Graph`] declares its
//! parameters by name and shape, and the compiler binds and lowers it.

pub mod builder;
pub mod ir;

pub use builder::{BuildError, Builder};
pub use ir::{Dim, Graph};
pub mod backbones;
pub mod filters;
pub mod zoo;

pub use zoo::{Backbone, Filter, Settings, Variant};
