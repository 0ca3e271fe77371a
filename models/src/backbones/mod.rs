//! The four backbones. Each builds the whole eval graph of its variants, calling the filters of
//! [`crate::filters`] at the cost volume.

pub mod dispnetc;
pub mod ganet;
pub mod gcnet;
pub mod psmnet;
