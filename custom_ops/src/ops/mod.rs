//! One module per op: schema, attribute parsing, shape inference and the reference kernel.

pub mod ccv;
pub mod corr1d;
pub mod dfn;
pub mod lga;
pub mod pac;
pub mod sabf;
pub mod sga;
