#![doc = include_str!("../README.md")]
//!
//! This crate is a facade: `use aimd::*` gives the whole engine of [`aimd_core`].

pub use aimd_core::*;
