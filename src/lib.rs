//! Facade over [`aimd_core`]: `use aimd::*` gives the whole engine.
pub use aimd_core::*;
