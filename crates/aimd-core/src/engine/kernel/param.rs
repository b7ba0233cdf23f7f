//! The per-agent or common parameters of a chunk (`alpha`, `beta`, draws): [`Param`],
//! resolved once per chunk and spanned to it.

/// A per-agent or common parameter, resolved once per chunk.
pub(crate) trait Param: Copy {
    /// Whether the type holds one value for every agent.
    const COMMON: bool = false;
    fn at(self, i: usize) -> f64;
    /// The parameter of agents `lo..lo + len` only, indexed from 0: the kernel spans
    /// every input to the chunk's length once, so that indexing inside its loop needs no
    /// bounds check and the loop vectorises.
    fn span(self, lo: usize, len: usize) -> Self;
}

impl Param for f64 {
    const COMMON: bool = true;
    #[inline(always)]
    fn at(self, _i: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn span(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

impl Param for &[f64] {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        self[i]
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        &self[lo..lo + len]
    }
}

/// A parameter that is common or per agent, decided at run time (the faulty-channel path,
/// where a per-element branch is cheap next to the per-agent bits).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Column<'a> {
    Common(f64),
    PerAgent(&'a [f64]),
}

impl Param for Column<'_> {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        match self {
            Column::Common(v) => v,
            Column::PerAgent(s) => s[i],
        }
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        match self {
            Column::Common(v) => Column::Common(v),
            Column::PerAgent(s) => Column::PerAgent(&s[lo..lo + len]),
        }
    }
}
