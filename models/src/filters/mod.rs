//! The content-adaptive filters and their guidance networks.
pub mod sga;
pub mod dfn;
pub mod pac;
pub mod sabf;
