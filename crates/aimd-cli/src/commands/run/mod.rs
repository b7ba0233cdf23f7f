//! `aimd-cli run`.

pub(crate) mod sweep;
