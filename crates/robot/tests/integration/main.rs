//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

mod ordinary_mjcf;
mod profile_validation;
