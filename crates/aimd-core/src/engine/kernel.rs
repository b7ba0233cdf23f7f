//! The per-chunk update loops: pure functions over slices, no allocation, no dispatch.
//!
//! One chunk is a fixed range of agents for one resource. The engine hands each chunk its
//! demands `x`, averages `xbar` and, for a decrease, the raw scaling factors; the kernel
//! updates both arrays in place and returns the chunk's partial sums. Partial sums are
//! combined in chunk order, so results do not depend on how chunks are scheduled.

/// Agents per chunk ([`CHUNK_AGENTS`](crate::CHUNK_AGENTS)).
pub(crate) const CHUNK: usize = crate::exact::CHUNK_AGENTS;

/// A per-agent or common parameter, resolved once per chunk.
pub(crate) trait Param: Copy {
    /// Whether the type holds one value for every agent.
    const COMMON: bool = false;
    fn at(self, i: usize) -> f64;
    /// The parameter of agents `lo..lo + len` only, indexed from 0: the kernel windows
    /// every input to the chunk's length once, so that indexing inside its loop needs no
    /// bounds check and the loop vectorises.
    fn window(self, lo: usize, len: usize) -> Self;
}

impl Param for f64 {
    const COMMON: bool = true;
    #[inline(always)]
    fn at(self, _i: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn window(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

impl Param for &[f64] {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        self[i]
    }
    #[inline(always)]
    fn window(self, lo: usize, len: usize) -> Self {
        &self[lo..lo + len]
    }
}

/// The age factors of the running average and who participates, resolved once per chunk.
///
/// With a fixed population every agent has the same age and all participate ([`Shared`]),
/// which compiles to exactly the loops without churn; with agents coming and going each
/// agent's average runs over its own life and absent agents hold still ([`PerAgent`]).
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
    /// The clock of agents `lo..lo + len` only (see [`Param::window`]).
    fn window(self, lo: usize, len: usize) -> Self;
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
pub(crate) struct Shared {
    pub kp1: f64,
    pub kp2: f64,
    /// `1 / kp2`, computed once per step: the average multiplies by it instead of dividing
    /// every element (a division costs several multiplications' throughput).
    pub inv_kp2: f64,
}

impl Shared {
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

impl Clock for Shared {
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
    fn window(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

/// Agents with their own start step; absent agents keep `x = 0` and a frozen average.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PerAgent<'a> {
    /// The current step `k`.
    pub k: f64,
    /// Step at which each agent (of the chunk) joined.
    pub born: &'a [f64],
    /// Whether each agent (of the chunk) participates.
    pub active: &'a [bool],
}

impl Clock for PerAgent<'_> {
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
    fn window(self, lo: usize, len: usize) -> Self {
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
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            inner: self.inner.window(lo, len),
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
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            inner: self.inner.window(lo, len),
        }
    }
    #[inline(always)]
    fn update(self, _i: usize, xbar: f64, _x: f64) -> f64 {
        xbar
    }
}

/// Ages of every kind, decided at run time: [`Shared`] or [`PerAgent`] (see [`AnyClock`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Ages<'a> {
    Shared(Shared),
    PerAgent(PerAgent<'a>),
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
    fn window(self, lo: usize, len: usize) -> Self {
        match self {
            Ages::Shared(c) => Ages::Shared(c.window(lo, len)),
            Ages::PerAgent(c) => Ages::PerAgent(c.window(lo, len)),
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
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            ages: self.ages.window(lo, len),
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
    fn window(self, lo: usize, len: usize) -> Self {
        match self {
            Column::Common(v) => Column::Common(v),
            Column::PerAgent(s) => Column::PerAgent(&s[lo..lo + len]),
        }
    }
}

/// What one chunk reports back.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChunkOut {
    /// Sum of the new demands.
    pub sum_x: f64,
    /// Clamped `lambda` evaluations.
    pub clamped: u64,
    /// First non-finite value in the chunk: (offset, quantity, value).
    pub bad: Option<(usize, &'static str, f64)>,
    /// Event bits the chunk's agents missed (lossy channel).
    pub lost: u64,
}

/// Sum with 8 independent lanes: vectorisable, and fixed-order so it is reproducible.
#[inline(always)]
pub(crate) fn lane_sum(v: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let mut rest = v;
    // `split_at` rather than an iterator adaptor: in the large kernel functions LLVM stops
    // inlining `chunks_exact`/`zip`, and the outlined iterator does not vectorise.
    while rest.len() >= 8 {
        let (block, tail) = rest.split_at(8);
        for k in 0..8 {
            lanes[k] += block[k];
        }
        rest = tail;
    }
    fold_lanes(lanes, rest)
}

/// [`lane_sum`] of `a` and of `b` (`b` at least as long) in one pass: the same lanes added
/// in the same order, so the same two sums, with one loop's overhead instead of two (what
/// counts for small chunks).
#[inline(always)]
pub(crate) fn lane_sum2(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (mut ra, mut rb) = (a, &b[..a.len()]);
    let (mut la, mut lb) = ([0.0f64; 8], [0.0f64; 8]);
    while ra.len() >= 8 && rb.len() >= 8 {
        let ((x, a_rest), (y, b_rest)) = (ra.split_at(8), rb.split_at(8));
        for k in 0..8 {
            la[k] += x[k];
            lb[k] += y[k];
        }
        (ra, rb) = (a_rest, b_rest);
    }
    (fold_lanes(la, ra), fold_lanes(lb, rb))
}

/// The 8 lanes added as `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))`, then the
/// elements past the last block in order. The lanes pass through `black_box` because,
/// seeing this tree, LLVM otherwise lays the lanes out as the pairs `(l0, l4), (l1, l5), ...`
/// in 2-wide registers so the tree's first level is one vector add, and the loop above pays
/// for it with a shuffle per element (three times the instructions per block in callgrind);
/// behind the barrier the loop keeps the natural lanes in two 4-wide adds per block. The
/// sums are the same bits either way.
#[inline(always)]
fn fold_lanes(l: [f64; 8], rest: &[f64]) -> f64 {
    let l = std::hint::black_box(l);
    let s = ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]));
    add_in_order(s, rest)
}

/// `s + rest[0] + rest[1] + ...` in order (fewer than 8 elements): a run of 4 written out,
/// so the usual remainder of 4 takes no loop.
#[inline(always)]
fn add_in_order(mut s: f64, mut rest: &[f64]) -> f64 {
    if let Some((four, tail)) = rest.split_first_chunk::<4>() {
        s = (((s + four[0]) + four[1]) + four[2]) + four[3];
        rest = tail;
    }
    for &r in rest {
        s += r;
    }
    s
}

/// The running average update of docs/model.md section 2, `((k+1) xbar + x) / (k+2)`, as
/// `((k+1) xbar + x) * (1 / (k+2))` with the reciprocal computed once per step (the
/// transcription in `tests/engine_reference.rs` rounds in the same order).
#[inline(always)]
fn average(kp1: f64, inv_kp2: f64, xbar: f64, x: f64) -> f64 {
    (kp1 * xbar + x) * inv_kp2
}

pub(crate) fn first_non_finite(v: &[f64], what: &'static str) -> Option<(usize, &'static str, f64)> {
    v.iter().position(|a| !a.is_finite()).map(|i| (i, what, v[i]))
}

/// Which agents of a chunk heard a capacity event (and back off); the others increase.
pub(crate) trait Heard: Copy {
    /// Whether all agents of the chunk heard the same, known from the type (a perfect
    /// channel): the kernel then runs its blocks of 8 and 4 (see [`update`]).
    const SAME_FOR_ALL: bool = false;
    fn at(self, i: usize) -> bool;
    /// Agents `lo..lo + len` only (see [`Param::window`]).
    fn window(self, lo: usize, len: usize) -> Self;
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
    fn window(self, _lo: usize, _len: usize) -> Self {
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
    fn window(self, _lo: usize, _len: usize) -> Self {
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
    fn window(self, lo: usize, len: usize) -> Self {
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
    fn window(self, lo: usize, len: usize) -> Self {
        &self[lo..lo + len]
    }
}

/// How an agent that heard a capacity event backs off: the one place the algorithms differ.
pub(crate) trait Decrease: Copy {
    /// The new demand of agent `i` from its demand `x`; a `lambda` the clamp into `[0, 1]`
    /// changed is counted in `clamped`.
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64;
    /// The rule of agents `lo..lo + len` only (see [`Param::window`]).
    fn window(self, lo: usize, len: usize) -> Self;
    /// Whether the rule has raw scaling factors ([`raw`](Decrease::raw)).
    const RAW: bool = false;
    /// The raw scaling factor of agent `i` (0 for a rule without one): the kernel adds them
    /// up as it reads them, so that a chunk whose factors need checking ([`bad_factor`]
    /// (Decrease::bad_factor)) needs no pass of its own when they are finite.
    #[inline(always)]
    fn raw(self, _i: usize) -> f64 {
        0.0
    }
    /// The first non-finite raw factor of the chunk, as the chunk's `gradient` error, where
    /// the factors are a cost's fresh values to check (else `None`). Which one is first does
    /// not depend on the order any sum of them was taken in: a non-finite value makes every
    /// sum non-finite, and a sum of finite values that overflows finds none.
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        None
    }
}

/// The first non-finite value of `lambda` as a `gradient` error if `check` (see
/// [`Decrease::bad_factor`]).
#[inline(always)]
fn bad_factor(check: bool, lambda: &[f64]) -> Option<(usize, &'static str, f64)> {
    if check && !lane_sum(lambda).is_finite() {
        first_non_finite(lambda, "gradient")
    } else {
        None
    }
}

/// D-AIMD: `x *= lambda * beta + 1 - lambda` (docs/model.md section 2).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Deterministic<'a, B> {
    /// Raw (unclamped) scaling factors of the chunk's agents, before `gamma`.
    pub lambda: &'a [f64],
    /// Multiplies every `lambda` first (the `Gamma` of ratios not yet scaled, else 1).
    pub gamma: f64,
    pub beta: B,
    /// Whether `lambda` holds a cost's fresh values, not yet checked for finiteness (see
    /// [`Decrease::bad_factor`]).
    pub check: bool,
}

/// S-AIMD: with probability `lambda`, `x *= beta`; `uniform.at(i)` in `[0, 1)` (docs/model.md
/// section 4).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stochastic<'a, B, U> {
    /// Raw (unclamped) scaling factors of the chunk's agents, before `gamma`.
    pub lambda: &'a [f64],
    /// Multiplies every `lambda` first (the `Gamma` of ratios not yet scaled, else 1).
    pub gamma: f64,
    /// The agents' draws: a slice the draws were filled into, or a keyed stream that computes
    /// each agent's draw inside the loop (`draws::Stream`, the AVX-512 copy's).
    pub uniform: U,
    pub beta: B,
    /// As [`Deterministic::check`].
    pub check: bool,
}

/// Classic AIMD: `lambda = 1`, `x *= beta`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Classic<B> {
    pub beta: B,
}

/// The rule of a chunk in which nobody backs off (never asked).
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoDecrease;

impl<B: Param> Decrease for Deterministic<'_, B> {
    const RAW: bool = true;
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64 {
        let lam = clamp_lambda(self.gamma * self.lambda[i], clamped);
        (lam * self.beta.at(i) + 1.0 - lam) * x
    }
    #[inline(always)]
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            lambda: &self.lambda[lo..lo + len],
            gamma: self.gamma,
            beta: self.beta.window(lo, len),
            check: self.check,
        }
    }
    #[inline(always)]
    fn raw(self, i: usize) -> f64 {
        self.lambda[i]
    }
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        bad_factor(self.check, self.lambda)
    }
}

impl<B: Param, U: Param> Decrease for Stochastic<'_, B, U> {
    const RAW: bool = true;
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64 {
        let lam = clamp_lambda(self.gamma * self.lambda[i], clamped);
        if self.uniform.at(i) < lam {
            self.beta.at(i) * x
        } else {
            x
        }
    }
    #[inline(always)]
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            lambda: &self.lambda[lo..lo + len],
            gamma: self.gamma,
            uniform: self.uniform.window(lo, len),
            beta: self.beta.window(lo, len),
            check: self.check,
        }
    }
    #[inline(always)]
    fn raw(self, i: usize) -> f64 {
        self.lambda[i]
    }
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        bad_factor(self.check, self.lambda)
    }
}

impl<B: Param> Decrease for Classic<B> {
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, _clamped: &mut u64) -> f64 {
        self.beta.at(i) * x
    }
    #[inline(always)]
    fn window(self, lo: usize, len: usize) -> Self {
        Self {
            beta: self.beta.window(lo, len),
        }
    }
}

impl Decrease for NoDecrease {
    #[inline(always)]
    fn decrease(self, _i: usize, x: f64, _clamped: &mut u64) -> f64 {
        x
    }
    #[inline(always)]
    fn window(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

/// One chunk's step, for every algorithm, channel and averaging: each present agent that
/// heard an event backs off by `rule`, the others add `alpha`; the average moves by `clock`.
/// Returns the chunk's partial sums: the [`lane_sum`] of the new demands and, for the
/// finiteness check, a sum of the new averages (and of the raw factors where the rule's
/// need checking, see [`Decrease::bad_factor`]; a non-finite factor is the chunk's error
/// before any non-finite demand or average).
///
/// Where the type says every agent is present and hears the same (a fixed population on a
/// perfect channel, the common case) and the chunk is not a full one (a small population's
/// column, or a large one's last chunk), the chunk runs in blocks of 8 agents, then one of
/// 4, then single agents ([`blocks`]): each block reads its agents, computes and then writes
/// them, so it vectorises without the runtime check that the arrays do not overlap which a
/// loop over agents needs and without a scalar loop over the last agents, and the sums are
/// taken in the same pass in the order of [`lane_sum`] (callgrind, `steps 60 20000`, one
/// thread: 64.0M -> 54.5M instructions for D-AIMD, 87.8M -> 79.8M for S-AIMD). Otherwise
/// (per-agent bits or ages, or a full chunk, over which those fixed costs are spread and
/// where S-AIMD's blocks spill registers: `steps 100000 40 stochastic` took 2.6% more
/// instructions in blocks) a loop over agents does the update and the sums follow it: with
/// the sums in that loop, the loop did not vectorise (a reduction across blocks of 8), and a
/// chunk is still in L1 for them.
#[inline(always)]
pub(crate) fn update<H: Heard, A: Param, D: Decrease, C: Clock>(
    x: &mut [f64],
    xbar: &mut [f64],
    heard: H,
    alpha: A,
    rule: D,
    clock: C,
) -> ChunkOut {
    let n = x.len();
    let xbar = &mut xbar[..n];
    // Written out, not a closure: LLVM kept a closure returning S-AIMD's larger tuple out of
    // line (a call and its stack traffic on every decreasing column).
    let w = (
        heard.window(0, n),
        alpha.window(0, n),
        rule.window(0, n),
        clock.window(0, n),
    );
    let (sum_x, clamped, finite) = if H::SAME_FOR_ALL && C::ALL_PRESENT && n < CHUNK {
        blocks(w, x, xbar)
    } else {
        let mut clamped = 0u64;
        for (i, (x, xbar)) in x.iter_mut().zip(xbar.iter_mut()).enumerate() {
            let (xn, an) = one(w, i, *x, *xbar, &mut clamped);
            (*x, *xbar) = (xn, an);
        }
        let (sum_x, sum_avg) = lane_sum2(x, xbar);
        (sum_x, clamped, sum_avg.is_finite() && w.2.bad_factor().is_none())
    };
    let mut out = ChunkOut {
        sum_x,
        clamped,
        bad: None,
        lost: 0,
    };
    // The sum of the averages is only a finiteness check: one add per element.
    if !(sum_x.is_finite() && finite) {
        out.bad = (w.2.bad_factor())
            .or_else(|| first_non_finite(x, "demand"))
            .or_else(|| first_non_finite(xbar, "average"));
    }
    out
}

/// Agents per strip of [`update_in_strips`]: a multiple of 8 (the lanes of [`lane_sum`]) that
/// divides [`CHUNK`], small enough that a strip's demands, averages, factors and cost codes
/// (28 bytes per agent: 14 KB) stay in L1 from the pass that computes the factors to the
/// update and its sums, and large enough that the three loops' fixed costs are spread thin.
pub(crate) const STRIP: usize = 512;

/// Raw scaling factors computed strip by strip ([`update_in_strips`]): agents
/// `lo..lo + out.len()` of the chunk at their averages `xbar` into `out`.
pub(crate) trait Factors: Copy {
    fn fill(self, lo: usize, xbar: &[f64], out: &mut [f64]);
}

/// A decrease rule that can take its raw factors a strip at a time ([`update_in_strips`]).
pub(crate) trait Ratios: Copy {
    type With<'l>: Decrease;
    /// The rule of agents `lo..lo + len` with their factors `lambda`; the rule's own
    /// `lambda` is not read (the strips bring theirs).
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Self::With<'l>;
}

impl<B: Param> Ratios for Deterministic<'_, B> {
    type With<'l> = Deterministic<'l, B>;
    #[inline(always)]
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Deterministic<'l, B> {
        Deterministic {
            lambda,
            gamma: self.gamma,
            beta: self.beta.window(lo, len),
            check: self.check,
        }
    }
}

impl<B: Param, U: Param> Ratios for Stochastic<'_, B, U> {
    type With<'l> = Stochastic<'l, B, U>;
    #[inline(always)]
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Stochastic<'l, B, U> {
        Stochastic {
            lambda,
            gamma: self.gamma,
            uniform: self.uniform.window(lo, len),
            beta: self.beta.window(lo, len),
            check: self.check,
        }
    }
}

/// [`update`] with the raw factors computed by `factors` into `buf` (the chunk's length)
/// and checked for finiteness, the fresh values of a cost. Where `update` would loop over
/// agents (a full chunk, or per-agent bits or ages), the chunk goes in strips of [`STRIP`]
/// agents: the factors of a strip, its update, then its sums, the strip's data still in L1
/// (a whole chunk's demands, averages, factors and codes are 57 KB, more than L1, so `update`
/// read the averages and factors back from L2). The demands' sum has the bits of
/// [`lane_sum`] over the chunk (its 8 lanes carried from strip to strip, the agents past the
/// last block of 8 added after them), the clamped count is the same, and the first
/// non-finite factor is the chunk's error before any demand or average, as in `update`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn update_in_strips<H: Heard, A: Param, R: Ratios, C: Clock, F: Factors>(
    x: &mut [f64],
    xbar: &mut [f64],
    heard: H,
    alpha: A,
    rule: R,
    clock: C,
    factors: F,
    buf: &mut [f64],
) -> ChunkOut {
    let n = x.len();
    let xbar = &mut xbar[..n];
    if H::SAME_FOR_ALL && C::ALL_PRESENT && n < CHUNK {
        // The blocks take their sums in the update's pass already.
        let lambda = &mut buf[..n];
        factors.fill(0, xbar, lambda);
        return update(x, xbar, heard, alpha, rule.strip(0, n, lambda), clock);
    }
    let buf = &mut buf[..STRIP.min(n)];
    let (mut lx, mut la) = ([0.0f64; 8], [0.0f64; 8]);
    let mut clamped = 0u64;
    let mut bad = None;
    let mut lo = 0;
    while lo < n {
        let len = STRIP.min(n - lo);
        let (xs, xbs, lambda) = (&mut x[lo..lo + len], &mut xbar[lo..lo + len], &mut buf[..len]);
        factors.fill(lo, xbs, lambda);
        let w = (
            heard.window(lo, len),
            alpha.window(lo, len),
            rule.strip(lo, len, lambda).window(0, len),
            clock.window(lo, len),
        );
        for (i, (x, xbar)) in xs.iter_mut().zip(xbs.iter_mut()).enumerate() {
            let (xn, an) = one(w, i, *x, *xbar, &mut clamped);
            (*x, *xbar) = (xn, an);
        }
        let factor_sum = strip_lanes(xs, xbs, lambda, &mut lx, &mut la);
        if bad.is_none() && !factor_sum.is_finite() {
            bad = first_non_finite(lambda, "gradient").map(|(i, what, v)| (lo + i, what, v));
        }
        lo += len;
    }
    let tail = n - n % 8;
    let sum_x = fold_lanes(lx, &x[tail..]);
    let mut out = ChunkOut {
        sum_x,
        clamped,
        bad,
        lost: 0,
    };
    // The sum of the averages is only a finiteness check.
    if bad.is_none() && !(sum_x.is_finite() && fold_lanes(la, &xbar[tail..]).is_finite()) {
        out.bad = first_non_finite(x, "demand").or_else(|| first_non_finite(xbar, "average"));
    }
    out
}

/// Adds a strip's demands and averages to the lanes `lx`, `la` carried over the chunk (its
/// blocks of 8; the agents past them, in the chunk's last strip only, are left to the
/// caller) and returns the sum of its factors (only its finiteness counts), in one pass.
#[inline(always)]
fn strip_lanes(x: &[f64], xbar: &[f64], lambda: &[f64], lx: &mut [f64; 8], la: &mut [f64; 8]) -> f64 {
    let n = x.len();
    let (mut rx, mut ra, mut rl) = (x, &xbar[..n], &lambda[..n]);
    let (mut sx, mut sa, mut sl) = (*lx, *la, [0.0f64; 8]);
    while rx.len() >= 8 && ra.len() >= 8 && rl.len() >= 8 {
        let ((bx, tx), (ba, ta), (bl, tl)) = (rx.split_at(8), ra.split_at(8), rl.split_at(8));
        for k in 0..8 {
            sx[k] += bx[k];
            sa[k] += ba[k];
            sl[k] += bl[k];
        }
        (rx, ra, rl) = (tx, ta, tl);
    }
    (*lx, *la) = (sx, sa);
    fold_lanes(sl, rl)
}

/// One agent's new demand and average from its demand `x` and average `xbar`; its inputs are
/// windowed to the chunk, so `i` is below every length. An absent agent holds still.
#[inline(always)]
fn one<H: Heard, A: Param, D: Decrease, C: Clock>(
    (heard, alpha, rule, clock): (H, A, D, C),
    i: usize,
    x: f64,
    xbar: f64,
    clamped: &mut u64,
) -> (f64, f64) {
    if clock.active(i) {
        let xn = if heard.at(i) {
            rule.decrease(i, x, clamped)
        } else {
            x + alpha.at(i)
        };
        (xn, clock.update(i, xbar, xn))
    } else {
        (x, xbar)
    }
}

/// The block path of [`update`] (every agent present and hearing the same): blocks of 8
/// agents whose new demands go into 8 lanes, then at most one block of 4 and single agents,
/// whose new demands are added after the lanes in order: the sum of [`lane_sum`] over the
/// new demands, bit for bit. The new averages and the raw factors are added up only to see
/// whether all are finite, so in any order (into 4 lanes, which leaves registers for the
/// update; see [`Decrease::bad_factor`]), and so are the clamped counts. Returns the sum of
/// the demands, the clamped count and whether the averages and factors are all finite or
/// their sum overflowed (then the caller looks for the first non-finite one).
#[inline(always)]
fn blocks<H: Heard, A: Param, D: Decrease, C: Clock>(
    w: (H, A, D, C),
    x: &mut [f64],
    xbar: &mut [f64],
) -> (f64, u64, bool) {
    let n = x.len();
    let xbar = &mut xbar[..n];
    let mut lx = [0.0f64; 8];
    let mut acc = Checks::default();
    let mut base = 0;
    while base + 8 <= n {
        let nx = block::<8, H, A, D, C>(w, base, x, xbar, &mut acc);
        for k in 0..8 {
            lx[k] += nx[k];
        }
        base += 8;
    }
    let mut sx = fold_lanes(lx, &[]);
    if base + 4 <= n {
        let nx = block::<4, H, A, D, C>(w, base, x, xbar, &mut acc);
        sx = add_in_order(sx, &nx);
        base += 4;
    }
    while base < n {
        let [nx] = block::<1, H, A, D, C>(w, base, x, xbar, &mut acc);
        sx += nx;
        base += 1;
    }
    let f = acc.finite;
    let finite = ((f[0] + f[1]) + (f[2] + f[3])).is_finite();
    (sx, acc.clamped.iter().sum(), finite)
}

/// The lanes of [`blocks`]' checks: the sum of the new averages and raw factors (only its
/// finiteness counts) and the clamped counts, each agent `k` of a block in lane `k % 4`.
#[derive(Default)]
struct Checks {
    finite: [f64; 4],
    clamped: [u64; 4],
}

/// Agents `base..base + W` (`W` 8, 4 or 1): all read, then all computed, then all written,
/// so no store can change a later read and the block vectorises as it stands. Returns the
/// new demands; the averages and factors go into `acc`.
#[inline(always)]
fn block<const W: usize, H: Heard, A: Param, D: Decrease, C: Clock>(
    (heard, alpha, rule, clock): (H, A, D, C),
    base: usize,
    x: &mut [f64],
    xbar: &mut [f64],
    acc: &mut Checks,
) -> [f64; W] {
    let w = (
        heard.window(base, W),
        alpha.window(base, W),
        rule.window(base, W),
        clock.window(base, W),
    );
    let x: &mut [f64; W] = (&mut x[base..base + W]).try_into().expect("a block of W agents");
    let xbar: &mut [f64; W] = (&mut xbar[base..base + W]).try_into().expect("a block of W agents");
    let (x0, a0) = (*x, *xbar);
    let (mut nx, mut na) = ([0.0f64; W], [0.0f64; W]);
    for k in 0..W {
        (nx[k], na[k]) = one(w, k, x0[k], a0[k], &mut acc.clamped[k % 4]);
        acc.finite[k % 4] += na[k];
        if D::RAW {
            acc.finite[k % 4] += w.2.raw(k);
        }
    }
    (*x, *xbar) = (nx, na);
    nx
}

/// Additive increase, shared by every algorithm: `x += alpha`.
#[inline(always)]
pub(crate) fn increase<A: Param, C: Clock>(x: &mut [f64], xbar: &mut [f64], alpha: A, clock: C) -> ChunkOut {
    update(x, xbar, Nobody, alpha, NoDecrease, clock)
}

/// Raw scaling factors `Gamma * grad / xbar` into `lambda` (in place over the gradients),
/// with the rule of docs/model.md section 2.2 where `xbar = 0`: `ratio_at_zero(i)` gives the finite limit of
/// `grad / x` or `None` (then `lambda = 1`).
#[inline(always)]
pub(crate) fn scaling_factors(
    gamma_norm: f64,
    xbar: &[f64],
    grad_to_lambda: &mut [f64],
    ratio_at_zero: impl Fn(usize) -> Option<f64>,
) {
    let n = grad_to_lambda.len();
    let xbar = &xbar[..n];
    let mut any_zero = false;
    for i in 0..n {
        grad_to_lambda[i] = gamma_norm * grad_to_lambda[i] / xbar[i];
        any_zero |= xbar[i] == 0.0;
    }
    if any_zero {
        for i in 0..n {
            if xbar[i] == 0.0 {
                grad_to_lambda[i] = ratio_at_zero(i).map_or(1.0, |r| gamma_norm * r);
            }
        }
    }
}

/// `lambda` clamped into `[0, 1]`, counting every evaluation the clamp changed.
#[inline(always)]
pub(crate) fn clamp_lambda(raw: f64, clamped: &mut u64) -> f64 {
    let lam = raw.clamp(0.0, 1.0);
    // NaN compares unequal and is counted too; the finiteness check then stops the run.
    *clamped += u64::from(lam != raw);
    lam
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_sum_matches_plain_sum_on_exact_values() {
        let v: Vec<f64> = (0..1037).map(f64::from).collect();
        assert_eq!(lane_sum(&v), 1036.0 * 1037.0 / 2.0);
        assert!(lane_sum(&[1.0, f64::NAN]).is_nan());
    }

    #[test]
    fn lane_sum2_is_two_lane_sums() {
        for n in [0, 1, 7, 8, 9, 21, 60, 2048] {
            let a: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin()).collect();
            let b: Vec<f64> = (0..n + 3).map(|i| 1e-3 * i as f64 + 1.0 / (1.0 + i as f64)).collect();
            let (sa, sb) = lane_sum2(&a, &b);
            assert_eq!(
                (sa.to_bits(), sb.to_bits()),
                (lane_sum(&a).to_bits(), lane_sum(&b[..n]).to_bits()),
                "n = {n}"
            );
        }
    }

    #[test]
    fn zero_average_rule() {
        let mut g = [4.0, 4.0, 4.0];
        let xbar = [2.0, 0.0, 0.0];
        scaling_factors(0.5, &xbar, &mut g, |i| if i == 1 { Some(6.0) } else { None });
        assert_eq!(g, [1.0, 3.0, 1.0]);
    }

    #[test]
    fn clamping_counts() {
        let mut x = [1.0, 1.0, 1.0];
        let mut xb = [1.0, 1.0, 1.0];
        let out = update(
            &mut x,
            &mut xb,
            Everyone,
            0.0,
            Deterministic {
                lambda: &[-0.5, 0.5, 2.0],
                gamma: 1.0,
                beta: 0.5,
                check: false,
            },
            Shared::at_step(0),
        );
        assert_eq!(out.clamped, 2);
        assert_eq!(x, [1.0, 0.75, 0.5]);
        assert!(out.bad.is_none());
    }

    #[test]
    fn absent_agents_hold_still_and_ages_are_per_agent() {
        let mut x = [1.0, 0.0, 2.0];
        let mut xb = [1.0, 0.5, 2.0];
        let clock = PerAgent {
            k: 10.0,
            born: &[0.0, 0.0, 8.0],
            active: &[true, false, true],
        };
        increase(&mut x, &mut xb, 0.5, clock);
        assert_eq!(x, [1.5, 0.0, 2.5]);
        assert_eq!(
            xb,
            [(11.0 * 1.0 + 1.5) * (1.0 / 12.0), 0.5, (3.0 * 2.0 + 2.5) * (1.0 / 4.0)]
        );
        let out = update(
            &mut x,
            &mut xb,
            Everyone,
            0.0,
            Deterministic {
                lambda: &[0.5, f64::NAN, 2.0],
                gamma: 1.0,
                beta: 0.5,
                check: false,
            },
            clock,
        );
        assert_eq!(out.clamped, 1); // the absent agent's lambda is never evaluated
        assert_eq!(x[1], 0.0);
    }

    #[test]
    fn one_update_for_every_rule() {
        // 21 agents: two full lanes of 8 and a remainder of 5.
        let n = 21;
        let x0: Vec<f64> = (0..n).map(|i| 0.1 + i as f64 * 0.37).collect();
        let lam: Vec<f64> = (0..n).map(|i| (i as f64 - 3.0) * 0.07).collect();
        let u: Vec<f64> = (0..n).map(|i| ((i * 7) % 10) as f64 / 10.0).collect();
        let heard: Vec<bool> = (0..n).map(|i| i % 3 != 0).collect();
        let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.02 * i as f64).collect();
        let clock = Shared::at_step(4);
        let mut x = x0.clone();
        let mut xb = vec![1.0; n];
        let rule = Stochastic {
            lambda: &lam,
            gamma: 1.0,
            uniform: &u[..],
            beta: &beta[..],
            check: false,
        };
        let out = update(&mut x, &mut xb, &heard[..], 0.25, rule, clock);
        let mut clamped = 0;
        for i in 0..n {
            let l = lam[i].clamp(0.0, 1.0);
            clamped += u64::from(heard[i] && l != lam[i]);
            let want = if !heard[i] {
                x0[i] + 0.25
            } else if u[i] < l {
                beta[i] * x0[i]
            } else {
                x0[i]
            };
            assert_eq!(x[i], want, "agent {i}");
            assert_eq!(xb[i], (5.0 * 1.0 + want) * (1.0 / 6.0), "agent {i}");
        }
        assert!(clamped > 0 && x.iter().zip(&x0).any(|(a, b)| a < b));
        assert_eq!((out.sum_x, out.clamped), (lane_sum(&x), clamped));
        let mut y = x0.clone();
        let mut yb = vec![1.0; n];
        let out = update(&mut y, &mut yb, Everyone, 0.0, Classic { beta: 0.5 }, clock);
        assert!(y.iter().zip(&x0).all(|(a, b)| *a == 0.5 * b));
        assert_eq!((out.sum_x, out.clamped), (lane_sum(&y), 0));
        let rule = Deterministic {
            lambda: &lam,
            gamma: 1.0,
            beta: 0.5,
            check: false,
        };
        let out = update(&mut y, &mut yb, Everyone, 0.0, rule, clock);
        assert_eq!(
            out.clamped,
            lam.iter().filter(|l| !(0.0..=1.0).contains(*l)).count() as u64
        );
    }

    /// A chunk's update on demands and averages, by the block path (`true`) or the loop.
    type Update<'a> = dyn Fn(&mut [f64], &mut [f64], bool) -> ChunkOut + 'a;

    /// The block path (every agent present, hearing the same) and the loop over agents give
    /// the same bits: demands, averages, both sums, the clamped count and the error, for
    /// every length around the blocks of 8 and 4 and a full chunk, and every rule. The loop
    /// runs here on per-agent bits that are all set and ages that are all `k`, which are the
    /// same numbers (`1 / (k + 2)` either way).
    #[test]
    fn blocks_and_the_loop_give_the_same_bits() {
        let lens = (0..=41).chain([59, 60, 61, 63, 64, 2047, CHUNK]);
        for n in lens {
            let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
            let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
            let lam: Vec<f64> = (0..n).map(|i| (i as f64 * 0.73).sin() * 1.4).collect();
            let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 1000.0).collect();
            let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.0002 * i as f64).collect();
            let (all, born, k) = (vec![true; n], vec![0.0; n], 7u64);
            let ages = PerAgent {
                k: k as f64,
                born: &born,
                active: &all,
            };
            let both = |f: &Update<'_>| {
                let (mut x, mut a) = (x0.clone(), a0.clone());
                let fast = f(&mut x, &mut a, true);
                let (mut y, mut b) = (x0.clone(), a0.clone());
                let slow = f(&mut y, &mut b, false);
                let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!((bits(&x), bits(&a)), (bits(&y), bits(&b)), "n = {n}");
                assert_eq!(fast.sum_x.to_bits(), slow.sum_x.to_bits(), "n = {n}");
                assert_eq!(fast.sum_x.to_bits(), lane_sum(&x).to_bits(), "n = {n}");
                assert_eq!((fast.clamped, fast.bad), (slow.clamped, slow.bad), "n = {n}");
                (x, fast)
            };
            let stochastic = Stochastic {
                lambda: &lam,
                gamma: 0.9,
                uniform: &u[..],
                beta: &beta[..],
                check: true,
            };
            let (x, out) = both(&|x, a, fast| {
                if fast {
                    update(x, a, Everyone, 0.0, stochastic, Shared::at_step(k))
                } else {
                    update(x, a, &all[..], 0.0, stochastic, ages)
                }
            });
            let clamped = lam.iter().filter(|l| !(0.0..=1.0).contains(&(0.9 * **l))).count();
            assert_eq!(out.clamped, clamped as u64, "n = {n}");
            assert!(n < 8 || x.iter().zip(&x0).any(|(a, b)| a < b) && x.iter().zip(&x0).any(|(a, b)| a == b));
            let deterministic = Deterministic {
                lambda: &lam,
                gamma: 1.0,
                beta: 0.5,
                check: true,
            };
            both(&|x, a, fast| {
                if fast {
                    update(x, a, Everyone, 0.0, deterministic, Shared::at_step(k))
                } else {
                    update(x, a, &all[..], 0.0, deterministic, ages)
                }
            });
            let none = vec![false; n];
            let (x, _) = both(&|x, a, fast| {
                if fast {
                    let clock = Shared::at_step(k);
                    increase(
                        x,
                        a,
                        0.25,
                        Ewma {
                            inner: clock,
                            weight: 0.05,
                        },
                    )
                } else {
                    let clock = Ewma {
                        inner: ages,
                        weight: 0.05,
                    };
                    update(x, a, &none[..], 0.25, NoDecrease, clock)
                }
            });
            assert!(x.iter().zip(&x0).all(|(a, b)| *a == b + 0.25));
        }
    }

    /// A non-finite factor the kernel checks is the chunk's error, named `gradient` at its
    /// agent, before the demand it made non-finite; unchecked factors are the caller's and
    /// only their effect is reported. Finite factors whose sum overflows are no error.
    #[test]
    fn checked_factors_are_reported_first() {
        for n in [3, 8, 13, 60] {
            let mut lam = vec![0.5; n];
            lam[n - 2] = f64::NAN;
            let run = |lam: &[f64], check: bool, fast: bool| {
                let (mut x, mut a) = (vec![1.0; n], vec![1.0; n]);
                let all = vec![true; n];
                let rule = Deterministic {
                    lambda: lam,
                    gamma: 1.0,
                    beta: 0.5,
                    check,
                };
                if fast {
                    update(&mut x, &mut a, Everyone, 0.0, rule, Shared::at_step(0))
                } else {
                    update(&mut x, &mut a, &all[..], 0.0, rule, Shared::at_step(0))
                }
            };
            for fast in [true, false] {
                let out = run(&lam, true, fast);
                assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((n - 2, "gradient")), "n = {n}");
                let out = run(&lam, false, fast);
                assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((n - 2, "demand")), "n = {n}");
                let mut big = vec![1e308; n];
                big[0] = 0.5;
                let out = run(&big, true, fast);
                assert!(out.bad.is_none() && out.clamped == n as u64 - 1, "n = {n}");
            }
        }
    }

    /// Precomputed factors handed over strip by strip.
    #[derive(Clone, Copy)]
    struct Given<'a>(&'a [f64]);

    impl Factors for Given<'_> {
        fn fill(self, lo: usize, xbar: &[f64], out: &mut [f64]) {
            assert_eq!(xbar.len(), out.len());
            out.copy_from_slice(&self.0[lo..lo + out.len()]);
        }
    }

    /// A chunk's update by [`update_in_strips`] and by one pass (the factors given whole to
    /// [`update`]) from the same demands and averages: the same bits of both, of the demands'
    /// sum, the same clamped count and error. Returns the strips' result.
    fn strips_match_one_pass<H: Heard, A: Param, R: Ratios, C: Clock>(
        (x0, a0): (&[f64], &[f64]),
        (heard, alpha, rule, clock): (H, A, R, C),
        lam: &[f64],
        what: &str,
    ) -> ChunkOut {
        let n = x0.len();
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        let (mut x, mut a) = (x0.to_vec(), a0.to_vec());
        let strips = update_in_strips(&mut x, &mut a, heard, alpha, rule, clock, Given(lam), &mut vec![0.0; n]);
        let (mut y, mut b) = (x0.to_vec(), a0.to_vec());
        let whole = update(&mut y, &mut b, heard, alpha, rule.strip(0, n, lam), clock);
        assert_eq!((bits(&x), bits(&a)), (bits(&y), bits(&b)), "{what}");
        assert_eq!(strips.sum_x.to_bits(), whole.sum_x.to_bits(), "{what}");
        assert_eq!(strips.clamped, whole.clamped, "{what}");
        assert_eq!(strips.bad.map(|b| (b.0, b.1)), whole.bad.map(|b| (b.0, b.1)), "{what}");
        strips
    }

    /// S-AIMD's draws computed in the loop (`draws::Stream`, what the AVX-512 copy of the
    /// decrease takes) give, strip by strip, the bits of the draws filled first: each strip
    /// windows the stream at its own first agent. Runs in the tests' copy, so it checks the
    /// stream's numbers and offsets on a CPU without AVX-512 too (there
    /// `chunk::tests::fused_draws_give_the_filled_bits` compares the filled path with itself).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn streamed_draws_in_strips_give_the_filled_bits() {
        let draws = crate::engine::draws::Draws::new(11, 3);
        for (n, first) in [(CHUNK, 0), (CHUNK, 3 * CHUNK), (STRIP + 3, 7)] {
            let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
            let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
            let lam: Vec<f64> = (0..n).map(|i| 0.2 + 0.5 * (i as f64 * 0.73).sin().abs()).collect();
            let heard: Vec<bool> = (0..n).map(|i| i % 7 != 2).collect();
            let mut filled = vec![0.0; n];
            draws.fill_uniform(9, 2, first, &mut filled);
            let stream = draws.stream_anywhere(9, 2, first);
            fn rule<U: Param>(uniform: U) -> Stochastic<'static, f64, U> {
                Stochastic {
                    lambda: &[],
                    gamma: 0.9,
                    uniform,
                    beta: 0.5,
                    check: true,
                }
            }
            let clock = Shared::at_step(4);
            for per_agent in [false, true] {
                let (mut x, mut a) = (x0.clone(), a0.clone());
                let (mut y, mut b) = (x0.clone(), a0.clone());
                let mut buf = vec![0.0; n];
                let (g, u) = (Given(&lam), &filled[..]);
                let (s, f) = if per_agent {
                    let h = &heard[..];
                    (
                        update_in_strips(&mut x, &mut a, h, 0.25, rule(stream), clock, g, &mut buf),
                        update_in_strips(&mut y, &mut b, h, 0.25, rule(u), clock, g, &mut buf),
                    )
                } else {
                    (
                        update_in_strips(&mut x, &mut a, Everyone, 0.0, rule(stream), clock, g, &mut buf),
                        update_in_strips(&mut y, &mut b, Everyone, 0.0, rule(u), clock, g, &mut buf),
                    )
                };
                let what = format!("n = {n}, first = {first}, per-agent bits {per_agent}");
                let differ = (0..n).find(|&i| (x[i].to_bits(), a[i].to_bits()) != (y[i].to_bits(), b[i].to_bits()));
                assert_eq!(differ, None, "{what}: the first agent whose demand or average differs");
                assert_eq!((s.sum_x.to_bits(), s.clamped), (f.sum_x.to_bits(), f.clamped), "{what}");
                // Some agents backed off and some did not: the draws decided.
                let moved = x.iter().zip(&x0).filter(|(new, old)| new < old).count();
                assert!(moved > n / 10 && moved < n, "{what}: {moved} of {n} backed off");
            }
        }
    }

    /// The strips give the bits of one pass over the chunk for both rules, on per-agent bits
    /// (strips) and a perfect channel (strips for a full chunk, blocks below), at lengths
    /// around a strip and a chunk; a non-finite factor is found in whichever strip holds the
    /// first one, also after a strip whose finite factors' sum overflows.
    #[test]
    fn strips_give_the_bits_of_one_pass() {
        for n in [1, 7, 13, STRIP - 1, STRIP, STRIP + 1, STRIP + 44, 1000, 2047, CHUNK] {
            let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
            let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
            let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 1000.0).collect();
            let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.0002 * i as f64).collect();
            let heard: Vec<bool> = (0..n).map(|i| i % 5 != 1).collect();
            let smooth: Vec<f64> = (0..n).map(|i| (i as f64 * 0.73).sin() * 1.4).collect();
            let mut faulty = smooth.clone();
            if n > STRIP + 2 {
                faulty[..STRIP].fill(1e308);
            }
            if n > 2 {
                faulty[n - 2] = f64::NAN;
                faulty[n / 2] = f64::INFINITY;
            }
            let clock = Shared::at_step(3);
            for (lam, is_faulty) in [(&smooth, false), (&faulty, true)] {
                let det = Deterministic {
                    lambda: &[],
                    gamma: 0.9,
                    beta: &beta[..],
                    check: true,
                };
                let sto = Stochastic {
                    lambda: &[],
                    gamma: 0.9,
                    uniform: &u[..],
                    beta: 0.5,
                    check: true,
                };
                let at = |r| format!("n = {n}, run {r}, faulty {is_faulty}");
                let s = (&x0[..], &a0[..]);
                let outs = [
                    strips_match_one_pass(s, (Everyone, 0.0, det, clock), lam, &at(0)),
                    strips_match_one_pass(s, (&heard[..], 0.25, det, clock), lam, &at(1)),
                    strips_match_one_pass(s, (Everyone, 0.0, sto, clock), lam, &at(2)),
                    strips_match_one_pass(s, (&heard[..], 0.25, sto, clock), lam, &at(3)),
                ];
                for (r, out) in outs.iter().enumerate() {
                    let bad = out.bad.map(|b| (b.0, b.1));
                    if !is_faulty {
                        assert!(bad.is_none() && (n < 8 || out.clamped > 0), "{}", at(r));
                    } else if n > 2 {
                        assert_eq!(bad, Some(((n / 2).min(n - 2), "gradient")), "{}", at(r));
                    }
                }
            }
        }
    }

    #[test]
    fn non_finite_is_located() {
        let mut x = [1.0, f64::INFINITY];
        let mut xb = [1.0, 1.0];
        let out = increase(&mut x, &mut xb, 1.0, Shared::at_step(0));
        assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((1, "demand")));
    }
}
