//! The content-adaptive filters and their guidance networks.
