//! Bounds on what a run may take: the memory limit every estimate is checked against
//! ([`memory`]) and input read with a bounded size ([`bounded`]). Leaf machinery: it uses
//! nothing of the model, the engine or a run.

pub mod bounded;
pub mod memory;
