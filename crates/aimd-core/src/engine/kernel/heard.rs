//! Who of a chunk heard a capacity event ([`Heard`]): nobody, everyone, or each agent by its
//! own bit.

/// Which agents of a chunk heard a capacity event (and back off); the others increase.
pub(crate) trait Heard: Copy {
    /// Whether all agents of the chunk heard the same, known from the type (a perfect
    /// channel): the kernel then runs its blocks of 8 and 4 (see [`update`]).
    const SAME_FOR_ALL: bool = false;
    fn at(self, i: usize) -> bool;
    /// Agents `lo..lo + len` only (see [`Param::span`]).
    fn span(self, lo: usize, len: usize) -> Self;
}

/// No agent of the chunk heard one: all increase.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Nobody;

/// Every agent of the chunk heard one (a perfect channel on an event step): all back off.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Everyone;

impl Heard for Nobody {
    const SAME_FOR_ALL: bool = true;
    #[inline(always)]
    fn at(self, _i: usize) -> bool {
        false
    }
    #[inline(always)]
    fn span(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

impl Heard for Everyone {
    const SAME_FOR_ALL: bool = true;
    #[inline(always)]
    fn at(self, _i: usize) -> bool {
        true
    }
    #[inline(always)]
    fn span(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

/// Who heard, decided at run time: everyone or each agent by its own bit (the heard type of
/// the kernels that run for any setting, see [`AnyClock`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum AnyHeard<'a> {
    Everyone,
    Each(&'a [bool]),
}

impl Heard for AnyHeard<'_> {
    #[inline(always)]
    fn at(self, i: usize) -> bool {
        match self {
            AnyHeard::Everyone => true,
            AnyHeard::Each(e) => e[i],
        }
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        match self {
            AnyHeard::Everyone => AnyHeard::Everyone,
            AnyHeard::Each(e) => AnyHeard::Each(&e[lo..lo + len]),
        }
    }
}

/// Each agent's own bit (a lossy or late channel).
impl Heard for &[bool] {
    #[inline(always)]
    fn at(self, i: usize) -> bool {
        self[i]
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        &self[lo..lo + len]
    }
}
