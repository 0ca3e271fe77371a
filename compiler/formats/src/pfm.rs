//! PFM
