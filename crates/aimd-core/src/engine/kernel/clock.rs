//! The running average's clock ([`Clock`]): the agents' ages and who participates, and
//! what an average does with a new demand (the full mean, exponential forgetting, or held
//! for the sliding-window pass).

/// The age factors of the running average and who participates, resolved once per chunk.
///
/// With a fixed population every agent has the same age and all participate ([`SharedClock`]),
/// which compiles to exactly the loops without churn; with agents coming and going each
/// agent's average runs over its own life and absent agents hold still ([`AgentClocks`]).
pub(crate) trait Clock: Copy {
    /// Whether every agent participates, known from the type (a fixed population): the
    /// kernel then runs its blocks of 8 and 4 (see [`update`]).
    const ALL_PRESENT: bool = false;
    /// `(age + 1, age + 2)` of agent `i`, for `((age+1) xbar + x) / (age+2)`.
    fn factors(self, i: usize) -> (f64, f64);
    /// `1 / (age + 2)` of agent `i`, exactly `1.0 / factors(i).1`.
    fn inv_kp2(self, i: usize) -> f64;
    /// Whether agent `i` participates.
    fn active(self, i: usize) -> bool;
    /// The clock of agents `lo..lo + len` only (see [`Param::span`]).
    fn span(self, lo: usize, len: usize) -> Self;
    /// The new average from the old one and the new demand: the full-history mean of docs/model.md section 2
    /// `((age+1) xbar + x) / (age+2)` unless a forgetting average wraps the clock.
    #[inline(always)]
    fn update(self, i: usize, xbar: f64, x: f64) -> f64 {
        let (kp1, _) = self.factors(i);
        average(kp1, self.inv_kp2(i), xbar, x)
    }
}

/// Every agent is present and of age `k`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SharedClock {
    pub kp1: f64,
    pub kp2: f64,
    /// `1 / kp2`, computed once per step: the average multiplies by it instead of dividing
    /// every element (a division costs several multiplications' throughput).
    pub inv_kp2: f64,
}

impl SharedClock {
    /// The clock of step `k -> k+1` for agents that all started at step 0.
    pub(crate) fn at_step(k: u64) -> Self {
        let kp2 = (k + 2) as f64;
        Self {
            kp1: (k + 1) as f64,
            kp2,
            inv_kp2: 1.0 / kp2,
        }
    }
}

impl Clock for SharedClock {
    const ALL_PRESENT: bool = true;
    #[inline(always)]
    fn factors(self, _i: usize) -> (f64, f64) {
        (self.kp1, self.kp2)
    }
    #[inline(always)]
    fn inv_kp2(self, _i: usize) -> f64 {
        self.inv_kp2
    }
    #[inline(always)]
    fn active(self, _i: usize) -> bool {
        true
    }
    #[inline(always)]
    fn span(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

/// Agents with their own start step; absent agents keep `x = 0` and a frozen average.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AgentClocks<'a> {
    /// The current step `k`.
    pub k: f64,
    /// Step at which each agent (of the chunk) joined.
    pub born: &'a [f64],
    /// Whether each agent (of the chunk) participates.
    pub active: &'a [bool],
}

impl Clock for AgentClocks<'_> {
    #[inline(always)]
    fn factors(self, i: usize) -> (f64, f64) {
        let age = self.k - self.born[i];
        (age + 1.0, age + 2.0)
    }
    #[inline(always)]
    fn inv_kp2(self, i: usize) -> f64 {
        1.0 / self.factors(i).1
    }
    #[inline(always)]
    fn active(self, i: usize) -> bool {
        self.active[i]
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            k: self.k,
            born: &self.born[lo..lo + len],
            active: &self.active[lo..lo + len],
        }
    }
}

/// Exponential forgetting over any clock: weight `max(w, 1/(age+2))` on the newest demand.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ewma<C> {
    pub inner: C,
    pub weight: f64,
}

impl<C: Clock> Clock for Ewma<C> {
    const ALL_PRESENT: bool = C::ALL_PRESENT;
    #[inline(always)]
    fn factors(self, i: usize) -> (f64, f64) {
        self.inner.factors(i)
    }
    #[inline(always)]
    fn inv_kp2(self, i: usize) -> f64 {
        self.inner.inv_kp2(i)
    }
    #[inline(always)]
    fn active(self, i: usize) -> bool {
        self.inner.active(i)
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            inner: self.inner.span(lo, len),
            weight: self.weight,
        }
    }
    #[inline(always)]
    fn update(self, i: usize, xbar: f64, x: f64) -> f64 {
        let w = self.weight.max(self.inner.inv_kp2(i));
        xbar + w * (x - xbar)
    }
}

/// Leaves the average alone: the sliding-window pass sets it after the kernel.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Held<C> {
    pub inner: C,
}

impl<C: Clock> Clock for Held<C> {
    const ALL_PRESENT: bool = C::ALL_PRESENT;
    #[inline(always)]
    fn factors(self, i: usize) -> (f64, f64) {
        self.inner.factors(i)
    }
    #[inline(always)]
    fn inv_kp2(self, i: usize) -> f64 {
        self.inner.inv_kp2(i)
    }
    #[inline(always)]
    fn active(self, i: usize) -> bool {
        self.inner.active(i)
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            inner: self.inner.span(lo, len),
        }
    }
    #[inline(always)]
    fn update(self, _i: usize, xbar: f64, _x: f64) -> f64 {
        xbar
    }
}

/// Ages of every kind, decided at run time: [`SharedClock`] or [`AgentClocks`] (see [`AnyClock`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Ages<'a> {
    Shared(SharedClock),
    PerAgent(AgentClocks<'a>),
}

impl Clock for Ages<'_> {
    #[inline(always)]
    fn factors(self, i: usize) -> (f64, f64) {
        match self {
            Ages::Shared(c) => c.factors(i),
            Ages::PerAgent(c) => c.factors(i),
        }
    }
    #[inline(always)]
    fn inv_kp2(self, i: usize) -> f64 {
        match self {
            Ages::Shared(c) => c.inv_kp2(i),
            Ages::PerAgent(c) => c.inv_kp2(i),
        }
    }
    #[inline(always)]
    fn active(self, i: usize) -> bool {
        match self {
            Ages::Shared(c) => c.active(i),
            Ages::PerAgent(c) => c.active(i),
        }
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        match self {
            Ages::Shared(c) => Ages::Shared(c.span(lo, len)),
            Ages::PerAgent(c) => Ages::PerAgent(c.span(lo, len)),
        }
    }
}

/// What an average does with a new demand, decided at run time (see [`AnyClock`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Forgetting {
    /// The full-history mean ([`Clock::update`]'s default).
    Full,
    /// [`Ewma`] with this weight.
    Exponential(f64),
    /// [`Held`]: the window pass sets the averages.
    Held,
}

/// Every clock in one type, its kind decided at run time: the clock of the kernels that run
/// for any setting (a faulty channel's chunks, and every chunk on a CPU without AVX2), so
/// that one copy of each kernel serves them all. Each agent's arithmetic is exactly that of
/// the clock it stands for, so the numbers are the same bits as the specialised kernels'.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AnyClock<'a> {
    pub ages: Ages<'a>,
    pub forgetting: Forgetting,
}

impl Clock for AnyClock<'_> {
    #[inline(always)]
    fn factors(self, i: usize) -> (f64, f64) {
        self.ages.factors(i)
    }
    #[inline(always)]
    fn inv_kp2(self, i: usize) -> f64 {
        self.ages.inv_kp2(i)
    }
    #[inline(always)]
    fn active(self, i: usize) -> bool {
        self.ages.active(i)
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            ages: self.ages.span(lo, len),
            forgetting: self.forgetting,
        }
    }
    #[inline(always)]
    fn update(self, i: usize, xbar: f64, x: f64) -> f64 {
        match self.forgetting {
            Forgetting::Full => self.ages.update(i, xbar, x),
            Forgetting::Exponential(weight) => Ewma {
                inner: self.ages,
                weight,
            }
            .update(i, xbar, x),
            Forgetting::Held => Held { inner: self.ages }.update(i, xbar, x),
        }
    }
}

/// The running average update of docs/model.md section 2, `((k+1) xbar + x) / (k+2)`, as
/// `((k+1) xbar + x) * (1 / (k+2))` with the reciprocal computed once per step (the
/// transcription in `tests/engine_reference.rs` rounds in the same order).
#[inline(always)]
pub(super) fn average(kp1: f64, inv_kp2: f64, xbar: f64, x: f64) -> f64 {
    (kp1 * xbar + x) * inv_kp2
}
