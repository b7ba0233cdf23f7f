//! Bounds on what a run may take: the memory a run or an engine needs before it allocates
//! ([`footprint`]), the limit it is checked against ([`memory`]), and input read with a
//! bounded size ([`bounded`]).

pub mod bounded;
pub(crate) mod footprint;
pub mod memory;
