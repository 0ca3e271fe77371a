//! The dafc compiler (work in progress: see issue 3).
