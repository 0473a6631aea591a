//! Cross-crate integration tests for tfstl live in `tests/tests/`; this library holds their
//! shared helpers.

pub mod mutate;
pub mod tiny;
