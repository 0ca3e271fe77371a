//! The content-adaptive filters and their guidance networks.
pub mod dfn;
pub mod pac;
pub mod sabf;
pub mod sga;
