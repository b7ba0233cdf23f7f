//! The reduction seam: how the partial sums of chunks and shards become one number.
//!
//! Every sum the engine reports over agents (the total demand the control unit observes,
//! and the sums, costs, spreads and distances of a recorded step) is combined from
//! partials of fixed chunks of agents. The partials are added *exactly*, in a fixed-point
//! [`ExactSum`] whose integer limbs cover the whole range of `f64`, and the result is
//! rounded once, to nearest (ties to even). Integer addition is associative, so the
//! result is the same however the chunks are grouped: on one thread or many, in one
//! process or split into [`Shard`]s of any sizes, and across processes with a plain
//! integer `MPI_SUM` of the limbs.
//!
//! A shard is a contiguous range of the global agents starting on a chunk boundary. Its
//! engine computes its own chunks and hands its integer partials to a [`Combine`], which
//! sums them over all shards of the run and hands every shard the same total.

use crate::engine::kernel::{ChunkOut, lane_sum};
use crate::error::AimdError;
use std::ops::Range;
use std::sync::{Arc, Barrier, Mutex};

/// Bits per limb digit; the rest of the `i64` is headroom for carries.
const DIGIT: u32 = 32;
/// Limbs of value: bit 0 is `2^-1074` (the smallest subnormal), the top limb has room for
/// sums far past `f64::MAX`.
const VALUE_LIMBS: usize = 67;
/// Counters of non-finite inputs: `+inf`, `-inf`, NaN.
const SPECIAL: usize = 3;
/// Length of an [`ExactSum`]'s integer form ([`ExactSum::limbs`]).
pub const LIMBS: usize = VALUE_LIMBS + SPECIAL;
/// Adds after which the limbs are normalised, long before an `i64` could overflow.
const RENORMALISE_AFTER: u32 = 1 << 29;

/// An exact sum of `f64` values as a fixed-point integer, rounded once when read.
///
/// The value is `sum_k limbs[k] * 2^(32 k - 1074)`; each add touches at most three limbs.
/// Two sums combine by adding their limbs ([`ExactSum::merge`], or an element-wise
/// integer sum of [`ExactSum::limbs`] across processes), so the order and grouping of the
/// inputs never changes the result. Non-finite inputs are counted and give `inf`/NaN as a
/// float sum would (`inf + -inf` is NaN); a finite sum beyond `f64::MAX` rounds to `inf`.
///
/// ```
/// # use aimd_core::ExactSum;
/// let mut s = ExactSum::new();
/// for x in [1e100, 1.0, -1e100, 1e-300] {
///     s.add(x);
/// }
/// assert_eq!(s.value(), 1.0 + 1e-300); // a float sum in this order gives 1e-300
/// ```
#[derive(Clone)]
pub struct ExactSum {
    limbs: [i64; LIMBS],
    /// Limbs `lo..hi` may be non-zero (the value limbs only); kept so small sums stay cheap.
    lo: usize,
    hi: usize,
    adds: u32,
    /// Finite non-zero values added since the last clear (saturating; a merge counts as
    /// many), and the first of them: a sum of one value is that value, read back without
    /// rounding the limbs (the common case of a population in one chunk).
    count: u32,
    only: f64,
}

impl std::fmt::Debug for ExactSum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExactSum")
            .field("value", &self.value())
            .finish_non_exhaustive()
    }
}

impl Default for ExactSum {
    fn default() -> Self {
        Self::new()
    }
}

impl ExactSum {
    /// The empty sum (0).
    pub const fn new() -> Self {
        Self {
            limbs: [0; LIMBS],
            lo: VALUE_LIMBS,
            hi: 0,
            adds: 0,
            count: 0,
            only: 0.0,
        }
    }

    /// Back to 0, clearing only what was touched.
    #[inline]
    pub fn clear(&mut self) {
        if self.lo < self.hi {
            self.limbs[self.lo..self.hi].fill(0);
        }
        self.limbs[VALUE_LIMBS..].fill(0);
        self.lo = VALUE_LIMBS;
        self.hi = 0;
        self.adds = 0;
        self.count = 0;
    }

    /// Adds `x` exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        if x == 0.0 {
            return;
        }
        if !x.is_finite() {
            let which = if x.is_nan() {
                2
            } else if x > 0.0 {
                0
            } else {
                1
            };
            self.limbs[VALUE_LIMBS + which] += 1;
            return;
        }
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as usize;
        let frac = bits & ((1 << 52) - 1);
        // x = mant * 2^(p - 1074)
        let (mant, p) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | (1 << 52), exp - 1)
        };
        let (k, s) = (p / DIGIT as usize, p % DIGIT as usize);
        let wide = u128::from(mant) << s;
        let d = [
            (wide & 0xffff_ffff) as i64,
            ((wide >> 32) & 0xffff_ffff) as i64,
            (wide >> 64) as i64,
        ];
        let limbs = &mut self.limbs[k..k + 3];
        if x > 0.0 {
            for (l, d) in limbs.iter_mut().zip(d) {
                *l += d;
            }
        } else {
            for (l, d) in limbs.iter_mut().zip(d) {
                *l -= d;
            }
        }
        self.lo = self.lo.min(k);
        self.hi = self.hi.max(k + 3);
        self.adds += 1;
        if self.count == 0 {
            self.only = x;
        }
        self.count = self.count.saturating_add(1);
        if self.adds >= RENORMALISE_AFTER {
            self.normalise();
        }
    }

    /// Adds every value of `v`.
    pub fn add_all(&mut self, v: &[f64]) {
        for &x in v {
            self.add(x);
        }
    }

    /// Adds another sum to this one (exact, associative, commutative).
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.limbs.iter_mut().zip(&other.limbs) {
            *a += b;
        }
        self.lo = self.lo.min(other.lo);
        self.hi = self.hi.max(other.hi);
        self.adds = self.adds.saturating_add(other.adds);
        self.count = u32::MAX;
        self.normalise();
    }

    /// Propagates carries so every value limb but the top one is a digit in `[0, 2^32)`.
    /// Afterwards the limbs of any number of sums (below 2^30 of them) can be added as
    /// plain integers without overflow.
    pub fn normalise(&mut self) {
        let hi = self.hi.min(VALUE_LIMBS);
        if self.lo >= hi {
            return;
        }
        let top = VALUE_LIMBS - 1;
        let (mut carry, mut k) = (0, self.lo);
        while k < top && (k < hi || carry != 0) {
            let v = self.limbs[k] + carry;
            carry = v >> DIGIT;
            self.limbs[k] = v - (carry << DIGIT);
            k += 1;
        }
        if k == top {
            self.limbs[top] += carry;
            self.hi = VALUE_LIMBS;
        } else {
            self.hi = hi.max(k);
        }
        self.adds = 0;
    }

    /// The integer form (normalised first): add these element-wise across sums, in any
    /// order, and read the total back with [`ExactSum::from_limbs`].
    pub fn limbs(&mut self) -> &[i64; LIMBS] {
        self.normalise();
        &self.limbs
    }

    /// A sum from its integer form (the element-wise total of [`ExactSum::limbs`] of fewer
    /// than 2^30 normalised sums).
    pub fn from_limbs(limbs: &[i64; LIMBS]) -> Self {
        let mut s = Self::new();
        s.limbs.copy_from_slice(limbs);
        s.lo = 0;
        s.hi = VALUE_LIMBS;
        s.count = u32::MAX;
        s.normalise();
        s
    }

    /// The sum, correctly rounded to the nearest `f64` (ties to even).
    pub fn value(&self) -> f64 {
        let [pos, neg, nan] = [0, 1, 2].map(|i| self.limbs[VALUE_LIMBS + i]);
        if nan > 0 || (pos > 0 && neg > 0) {
            return f64::NAN;
        }
        if pos > 0 {
            return f64::INFINITY;
        }
        if neg > 0 {
            return f64::NEG_INFINITY;
        }
        if self.count == 1 {
            return self.only;
        }
        if self.lo >= self.hi.min(VALUE_LIMBS) {
            return 0.0;
        }
        let mut d = self.clone();
        d.normalise();
        let negative = d.limbs[VALUE_LIMBS - 1] < 0;
        if negative {
            for l in &mut d.limbs[..VALUE_LIMBS] {
                *l = -*l;
            }
            d.lo = 0;
            d.hi = VALUE_LIMBS;
            d.normalise();
        }
        let mag = round_digits(&d.limbs[..VALUE_LIMBS]);
        if negative { -mag } else { mag }
    }
}

/// What [`ExactSum`] gives for the one value `v`: `v` itself, but `+0.0` for either zero
/// (a zero is not added).
#[inline]
fn exact_sum_of_one(v: f64) -> f64 {
    if v == 0.0 { 0.0 } else { v }
}

/// Bits `r..r+width` (width <= 64) of the non-negative digit string `digits`, and whether
/// any bit below `r` is set.
fn window(digits: &[i64], r: usize, width: usize) -> (u64, bool) {
    let k0 = r / DIGIT as usize;
    let mut w: u128 = 0;
    for i in (0..3).rev() {
        let digit = digits.get(k0 + i).copied().unwrap_or(0) as u128;
        w = (w << DIGIT) | digit;
    }
    let w = (w >> (r % DIGIT as usize)) & ((1u128 << width) - 1);
    let low_bits = digits[k0] as u64 & ((1u64 << (r % DIGIT as usize)) - 1);
    let sticky = low_bits != 0 || digits[..k0].iter().any(|&d| d != 0);
    (w as u64, sticky)
}

/// The nearest `f64` to a non-negative digit string (digits in `[0, 2^32)`).
fn round_digits(digits: &[i64]) -> f64 {
    let Some(top) = digits.iter().rposition(|&d| d != 0) else {
        return 0.0;
    };
    // Position of the leading one, bit 0 being 2^-1074.
    let lead = top * DIGIT as usize + 63 - (digits[top] as u64).leading_zeros() as usize;
    if lead <= 52 {
        // Below 2^-1021: the value is an exact multiple of 2^-1074 with at most 53 bits,
        // and its bits are the subnormal (or smallest normal) encoding itself.
        let (w, _) = window(digits, 0, 53);
        return f64::from_bits(w);
    }
    // Keep 53 bits from `lead` down, with one guard bit below them.
    let r = lead - 53;
    let (w, sticky) = window(digits, r, 54);
    let (mut mant, guard) = (w >> 1, w & 1 == 1);
    let mut lsb = r + 1; // position of mant's lowest bit
    if guard && (sticky || mant & 1 == 1) {
        mant += 1;
        if mant == 1 << 53 {
            mant >>= 1;
            lsb += 1;
        }
    }
    // A normal double mant * 2^(lsb - 1074) has biased exponent lsb + 1.
    let exp = lsb as u64 + 1;
    if exp >= 0x7ff {
        return f64::INFINITY;
    }
    f64::from_bits((exp << 52) | (mant & ((1 << 52) - 1)))
}

/// Combines the integer partials of the shards of one run.
///
/// Every shard calls the same methods in the same order with buffers of the same length;
/// each call returns when every shard's buffer holds the element-wise total over all
/// shards. An in-process group ([`ThreadGroup`]) and an MPI communicator (`aimd-mpi`)
/// implement it; a run that is not sharded never calls it.
pub trait Combine: Send + Sync {
    /// Element-wise integer sum over all shards, in place (`MPI_SUM` on `i64`).
    fn sum_i64(&self, buf: &mut [i64]);
    /// Element-wise maximum over all shards, in place (`MPI_MAX` on `f64`; NaN wins).
    fn max_f64(&self, buf: &mut [f64]);

    /// Every shard's `local` values, concatenated in shard order, on shard 0 (`Some`; the
    /// others get `None`): `MPI_Gatherv` to rank 0. `shard` is the caller's index and
    /// `counts[s]` the number of values shard `s` gives (the same `counts` on every shard,
    /// `local.len() == counts[shard]`). The bits arrive unchanged.
    ///
    /// The default sends the values through [`sum_i64`](Self::sum_i64) (each value's bit
    /// pattern from its owner, zeros from the others), so every shard holds a buffer of the
    /// total length for the call; an MPI communicator overrides it with point-to-point
    /// messages to rank 0, so a shard other than 0 never holds more than its own values.
    fn gather_f64(&self, shard: usize, local: &[f64], counts: &[usize]) -> Option<Vec<f64>> {
        let total: usize = counts.iter().sum();
        let start: usize = counts[..shard].iter().sum();
        let mut buf = vec![0i64; total];
        for (b, v) in buf[start..start + local.len()].iter_mut().zip(local) {
            *b = v.to_bits() as i64;
        }
        self.sum_i64(&mut buf);
        (shard == 0).then(|| buf.into_iter().map(|b| f64::from_bits(b as u64)).collect())
    }
}

/// The exact totals of `sums` and of the integer `counts` over every shard of `group`
/// (this process's own when `None`), in place: `sums` then hold the totals.
pub(crate) fn combine_exact(sums: &mut [ExactSum], counts: &mut [i64], group: Option<&dyn Combine>) -> Vec<f64> {
    if let Some(g) = group {
        let mut buf = Vec::with_capacity(sums.len() * LIMBS + counts.len());
        for s in sums.iter_mut() {
            buf.extend_from_slice(s.limbs());
        }
        buf.extend_from_slice(counts);
        g.sum_i64(&mut buf);
        for (k, s) in sums.iter_mut().enumerate() {
            *s = ExactSum::from_limbs(buf[k * LIMBS..(k + 1) * LIMBS].try_into().expect("LIMBS per sum"));
        }
        counts.copy_from_slice(&buf[sums.len() * LIMBS..]);
    }
    sums.iter().map(ExactSum::value).collect()
}

/// A contiguous range of the global agents run by one engine, with the group that combines
/// its partials with the other shards' ([`Engine::new_shard`](crate::Engine::new_shard)).
#[derive(Clone)]
pub struct Shard {
    /// The global agents of this shard; starts on a chunk boundary ([`CHUNK_AGENTS`]).
    pub agents: Range<usize>,
    /// Sums the shards' partials.
    pub group: Arc<dyn Combine>,
}

impl std::fmt::Debug for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shard")
            .field("agents", &self.agents)
            .finish_non_exhaustive()
    }
}

/// Agents per chunk: shards start on multiples of this.
pub const CHUNK_AGENTS: usize = crate::engine::kernel::CHUNK;

/// Splits `n` agents into `parts` contiguous shards on chunk boundaries, as even as the
/// chunks allow (trailing shards are empty when there are fewer chunks than parts).
pub fn shard_ranges(n: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.max(1);
    let chunks = n.div_ceil(CHUNK_AGENTS);
    (0..parts)
        .map(|p| {
            let lo = (chunks * p / parts * CHUNK_AGENTS).min(n);
            let hi = (chunks * (p + 1) / parts * CHUNK_AGENTS).min(n);
            lo..hi
        })
        .collect()
}

/// Shards of one process combined through shared memory: each shard runs on its own
/// thread and [`Combine`] calls meet at a barrier. For tests of sharded runs and for
/// checking that a split gives the same bits as the whole.
pub struct ThreadGroup {
    barrier: Barrier,
    parts: usize,
    ints: Mutex<Vec<i64>>,
    floats: Mutex<Vec<f64>>,
    arrived: Mutex<usize>,
}

impl std::fmt::Debug for ThreadGroup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThreadGroup")
            .field("parts", &self.parts)
            .finish_non_exhaustive()
    }
}

impl ThreadGroup {
    /// A group for `parts` shards, each on its own thread.
    pub fn new(parts: usize) -> Arc<Self> {
        Arc::new(Self {
            barrier: Barrier::new(parts),
            parts,
            ints: Mutex::new(Vec::new()),
            floats: Mutex::new(Vec::new()),
            arrived: Mutex::new(0),
        })
    }

    fn all_reduce<T: Copy + Send>(&self, store: &Mutex<Vec<T>>, buf: &mut [T], op: impl Fn(&mut T, T)) {
        // Phase 1: everyone folds its buffer in; the first to arrive sets it.
        {
            let mut acc = store.lock().unwrap_or_else(|e| e.into_inner());
            let mut arrived = self.arrived.lock().unwrap_or_else(|e| e.into_inner());
            if *arrived == 0 {
                acc.clear();
                acc.extend_from_slice(buf);
            } else {
                for (a, &b) in acc.iter_mut().zip(buf.iter()) {
                    op(a, b);
                }
            }
            *arrived += 1;
        }
        self.barrier.wait();
        // Phase 2: everyone reads the total.
        buf.copy_from_slice(&store.lock().unwrap_or_else(|e| e.into_inner())[..buf.len()]);
        if self.barrier.wait().is_leader() {
            *self.arrived.lock().unwrap_or_else(|e| e.into_inner()) = 0;
        }
        self.barrier.wait();
    }
}

impl Combine for ThreadGroup {
    fn sum_i64(&self, buf: &mut [i64]) {
        self.all_reduce(&self.ints, buf, |a, b| *a += b);
    }
    fn max_f64(&self, buf: &mut [f64]) {
        self.all_reduce(&self.floats, buf, |a, b| {
            if b.is_nan() || b > *a {
                *a = b;
            }
        });
    }
}

/// The reduction stage of an engine's step: the partial sums of its chunks in, the totals
/// the control unit observes next out, combined exactly, and with the other shards'
/// through the [`Combine`] of a sharded engine.
pub(crate) struct StepReduction {
    m: usize,
    /// Chunks per resource column.
    chunks: usize,
    /// Combines the partials with the other shards' (`None`: the engine runs every agent).
    group: Option<Arc<dyn Combine>>,
    /// What each chunk of the column being updated reported.
    partials: Vec<ChunkOut>,
    /// What each column reported, when every column is one chunk and a step moves them
    /// all in one call (`[j]`; empty otherwise).
    columns: Vec<ChunkOut>,
    /// What each chunk reported at each step of a block ([`block_partials_mut`]), as
    /// `[(j * chunks + c) * block + i]`: sized once, for blocks of up to `block` steps.
    ///
    /// [`block_partials_mut`]: Self::block_partials_mut
    block_partials: Vec<ChunkOut>,
    block: usize,
    /// A sharded block's integers, step after step (the `buf` of each step's
    /// [`combine`](Self::combine)), summed over the shards in one call for the whole block.
    block_buf: Vec<i64>,
    /// This step's demand sum of every chunk, `[j * chunks + c]`: the partials the exact
    /// reduction combines into the totals.
    chunk_sums: Vec<f64>,
    sums: Vec<ExactSum>,
    /// This step's clamped evaluations and lost bits per resource (before combining).
    step_clamped: Vec<u64>,
    step_lost: Vec<u64>,
    /// The integer buffer a sharded step combines.
    buf: Vec<i64>,
    /// A stop asked for here, and whether any shard has asked.
    stop_requested: bool,
    stop_agreed: bool,
}

impl StepReduction {
    /// The reduction of an engine of `n` agents and `m` resources.
    pub fn new(n: usize, m: usize, group: Option<Arc<dyn Combine>>) -> Self {
        let chunks = n.div_ceil(CHUNK_AGENTS);
        Self {
            m,
            chunks,
            group,
            partials: vec![ChunkOut::default(); chunks],
            columns: vec![ChunkOut::default(); if chunks == 1 { m } else { 0 }],
            block_partials: Vec::new(),
            block: 0,
            block_buf: Vec::new(),
            chunk_sums: vec![0.0; m * chunks],
            sums: vec![ExactSum::new(); m],
            step_clamped: vec![0; m],
            step_lost: vec![0; m],
            buf: Vec::new(),
            stop_requested: false,
            stop_agreed: false,
        }
    }

    /// Where the chunks of one column report.
    pub fn partials_mut(&mut self) -> &mut [ChunkOut] {
        &mut self.partials
    }

    /// Where the columns of a step of one chunk each report, column `j` at `[j]`.
    pub fn columns_mut(&mut self) -> &mut [ChunkOut] {
        &mut self.columns
    }

    /// [`collect`](Self::collect) of every column of a step whose columns are one chunk
    /// each ([`columns_mut`](Self::columns_mut)), in column order: the first column that
    /// found a non-finite value is the step's error (the columns after it never ran).
    pub fn collect_columns(&mut self, next: u64, offset: usize) -> crate::Result<()> {
        debug_assert_eq!((self.chunks, self.columns.len()), (1, self.m));
        for (j, p) in self.columns.iter().enumerate() {
            Self::take(
                &mut self.chunk_sums,
                &mut self.step_clamped,
                &mut self.step_lost,
                1,
                std::iter::once(p),
                j,
                next,
                offset,
            )?;
        }
        Ok(())
    }

    /// Room for the partials of blocks of up to `steps` steps (allocated here, once).
    pub fn reserve_block(&mut self, steps: usize) {
        self.block = steps;
        self.block_partials = vec![ChunkOut::default(); self.m * self.chunks * steps];
        if self.group.is_some() {
            self.block_buf = vec![0; steps * self.step_ints()];
        }
    }

    /// The integers one sharded step combines: `m` exact sums, the clamped and lost counts
    /// per resource, the stop and the failure flags.
    fn step_ints(&self) -> usize {
        self.m * LIMBS + 2 * self.m + 2
    }

    /// Stages step `i` of a sharded block: what [`combine`](Self::combine) would send for
    /// the partials just collected (`ok`: collected without error; else the failure flag).
    pub fn stage(&mut self, i: usize, ok: bool) {
        let per = self.step_ints();
        let mut buf = std::mem::take(&mut self.block_buf);
        self.encode(ok, &mut buf[i * per..(i + 1) * per]);
        self.block_buf = buf;
    }

    /// The integers a sharded step sends ([`step_ints`](Self::step_ints) of them) into
    /// `buf`: each resource's exact sum of the collected partials (none when `ok` is false),
    /// the clamped and lost counts, the stop request and the failure flag.
    fn encode(&mut self, ok: bool, buf: &mut [i64]) {
        let (m, chunks, per) = (self.m, self.chunks, self.step_ints());
        for j in 0..m {
            let s = &mut self.sums[j];
            s.clear();
            if ok {
                s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
            }
            buf[j * LIMBS..(j + 1) * LIMBS].copy_from_slice(s.limbs());
        }
        for j in 0..m {
            buf[m * LIMBS + j] = self.step_clamped[j] as i64;
            buf[m * LIMBS + m + j] = self.step_lost[j] as i64;
        }
        buf[per - 2] = i64::from(self.stop_requested);
        buf[per - 1] = i64::from(!ok);
    }

    /// Reads one step's integers summed over the shards (as [`encode`](Self::encode) laid
    /// them out): whether the shards agreed to stop, whether any failed, and else the totals
    /// the control unit observes next and the counts.
    fn decode(
        &mut self,
        buf: &[i64],
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let (m, per) = (self.m, self.step_ints());
        self.stop_agreed = buf[per - 2] > 0;
        if buf[per - 1] > 0 {
            local?;
            return Err(AimdError::input(
                "shard",
                format!("another shard failed at step {step}; its error ends the run"),
            ));
        }
        for j in 0..m {
            let limbs: &[i64; LIMBS] = buf[j * LIMBS..(j + 1) * LIMBS].try_into().expect("LIMBS per resource");
            totals[j] = ExactSum::from_limbs(limbs).value();
            clamped[j] += buf[m * LIMBS + j] as u64;
            lost[j] += buf[m * LIMBS + m + j] as u64;
        }
        Ok(())
    }

    /// Sums the first `b` staged steps over the shards: one [`Combine::sum_i64`] for the
    /// block instead of one per step (integer sums, so the same totals).
    pub fn combine_staged(&mut self, b: usize) {
        let per = self.step_ints();
        let group = self.group.clone().expect("a sharded engine stages its blocks");
        group.sum_i64(&mut self.block_buf[..b * per]);
    }

    /// Finishes step `i` of a combined block as [`combine`](Self::combine) finishes a step:
    /// the totals the control unit observes next, the counts, whether the shards agreed to
    /// stop and whether any failed.
    pub fn finish_staged(
        &mut self,
        i: usize,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let per = self.step_ints();
        let buf = std::mem::take(&mut self.block_buf);
        let r = self.decode(&buf[i * per..(i + 1) * per], local, step, totals, clamped, lost);
        self.block_buf = buf;
        r
    }

    /// Where the chunks of resource `j`'s column report in a block: `block` entries per
    /// chunk (the steps of the block in order), chunk after chunk.
    pub fn block_partials_mut(&mut self, j: usize) -> &mut [ChunkOut] {
        let per_column = self.chunks * self.block;
        &mut self.block_partials[j * per_column..(j + 1) * per_column]
    }

    /// [`collect`](Self::collect) for step `i` of a block: the partials of resource `j`'s
    /// column in the step to `next`, as the chunks reported them there.
    pub fn collect_block(&mut self, j: usize, i: usize, next: u64, offset: usize) -> crate::Result<()> {
        let (chunks, block) = (self.chunks, self.block);
        debug_assert!(i < block);
        let column = &self.block_partials[j * chunks * block..(j + 1) * chunks * block];
        let parts = column.iter().skip(i).step_by(block.max(1));
        Self::take(
            &mut self.chunk_sums,
            &mut self.step_clamped,
            &mut self.step_lost,
            chunks,
            parts,
            j,
            next,
            offset,
        )
    }

    /// Takes in the partials of resource `j`'s column just updated in the step to `next`
    /// (the engine's agents start at global `offset`): the first non-finite value any chunk
    /// found is the step's error.
    pub fn collect(&mut self, j: usize, next: u64, offset: usize) -> crate::Result<()> {
        let chunks = self.chunks;
        Self::take(
            &mut self.chunk_sums,
            &mut self.step_clamped,
            &mut self.step_lost,
            chunks,
            self.partials.iter(),
            j,
            next,
            offset,
        )
    }

    /// The body of [`collect`](Self::collect): `parts` holds the column's chunks in order.
    #[allow(clippy::too_many_arguments)]
    fn take<'p>(
        chunk_sums: &mut [f64],
        step_clamped: &mut [u64],
        step_lost: &mut [u64],
        chunks: usize,
        parts: impl Iterator<Item = &'p ChunkOut>,
        j: usize,
        next: u64,
        offset: usize,
    ) -> crate::Result<()> {
        let (mut clamped, mut lost) = (0, 0);
        for (c, p) in parts.enumerate() {
            if let Some((off, quantity, value)) = p.bad {
                return Err(AimdError::NonFinite {
                    quantity,
                    value,
                    step: next,
                    agent: offset + c * CHUNK_AGENTS + off,
                    resource: j,
                });
            }
            chunk_sums[j * chunks + c] = p.sum_x;
            clamped += p.clamped;
            lost += p.lost;
        }
        step_clamped[j] = clamped;
        step_lost[j] = lost;
        Ok(())
    }

    /// Recomputes the chunk sums from the `n x m` column-major `demand` after joins and
    /// leaves changed it: the same chunk sums the kernels produce.
    pub fn resum(&mut self, demand: &[f64], n: usize) {
        for (s, x) in self
            .chunk_sums
            .iter_mut()
            .zip(demand.chunks(n.max(1)).flat_map(|col| col.chunks(CHUNK_AGENTS)))
        {
            *s = lane_sum(x);
        }
    }

    /// Combines the chunk partials of the step (`local`: how the shard-local part of step
    /// `step` went) into the `totals` the control unit observes next, and adds the step's
    /// counts to `clamped` and `lost`: exactly, so the totals do not depend on how agents
    /// are split into chunks, threads or shards. A sharded engine also learns here whether
    /// any shard failed or asked to stop.
    pub fn combine(
        &mut self,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let m = self.m;
        if self.group.is_some() {
            return self.combine_shards(local, step, totals, clamped, lost);
        }
        local?;
        let (totals, clamped, lost) = (&mut totals[..m], &mut clamped[..m], &mut lost[..m]);
        let (step_clamped, step_lost) = (&self.step_clamped[..m], &self.step_lost[..m]);
        if self.chunks == 1 {
            // One chunk per column (at most CHUNK_AGENTS agents): the exact sum of one
            // value is that value, without the limbs.
            let sums = &self.chunk_sums[..m];
            for j in 0..m {
                totals[j] = exact_sum_of_one(sums[j]);
                clamped[j] += step_clamped[j];
                lost[j] += step_lost[j];
            }
            return Ok(());
        }
        let chunks = self.chunks;
        for j in 0..m {
            let s = &mut self.sums[j];
            s.clear();
            s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
            totals[j] = s.value();
            clamped[j] += step_clamped[j];
            lost[j] += step_lost[j];
        }
        Ok(())
    }

    /// [`combine`](Self::combine) of a shard: its integers summed with the other shards'.
    #[inline(never)]
    fn combine_shards(
        &mut self,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let group = self.group.clone().expect("a shard combines through its group");
        let mut buf = std::mem::take(&mut self.buf);
        buf.resize(self.step_ints(), 0); // allocates on the first step only
        self.encode(local.is_ok(), &mut buf);
        group.sum_i64(&mut buf);
        let r = self.decode(&buf, local, step, totals, clamped, lost);
        self.buf = buf;
        r
    }

    /// Asks to stop: a shard passes the request on with its next step; an engine that is
    /// not sharded agrees at once.
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
        if self.group.is_none() {
            self.stop_agreed = true;
        }
    }

    /// Whether a stop was requested here or, for a shard, by any shard by the last step.
    pub fn stop_agreed(&self) -> bool {
        self.stop_agreed
    }

    /// The group of a sharded engine.
    pub fn group(&self) -> Option<&dyn Combine> {
        self.group.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_of_one_value_is_the_exact_sum() {
        let tiny = f64::from_bits(1); // the smallest subnormal
        for v in [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e300,
            -1e-300,
            tiny,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            let want = exact(&[v]);
            assert_eq!(exact_sum_of_one(v).to_bits(), want.to_bits(), "{v:e}");
        }
        assert!(exact_sum_of_one(f64::NAN).is_nan() && exact(&[f64::NAN]).is_nan());
    }

    fn exact(v: &[f64]) -> f64 {
        let mut s = ExactSum::new();
        s.add_all(v);
        s.value()
    }

    #[test]
    fn exact_cases() {
        assert_eq!(exact(&[]), 0.0);
        assert_eq!(exact(&[0.1, 0.2]), 0.1 + 0.2); // one rounding, as IEEE addition
        assert_eq!(exact(&[1e100, 1.0, -1e100]), 1.0);
        assert_eq!(exact(&[f64::MAX, f64::MAX, -f64::MAX]), f64::MAX);
        assert_eq!(exact(&[f64::MAX, f64::MAX]), f64::INFINITY);
        assert_eq!(exact(&[-f64::MAX, -f64::MAX]), f64::NEG_INFINITY);
        let tiny = f64::from_bits(1);
        assert_eq!(exact(&[tiny, tiny, tiny]), f64::from_bits(3));
        assert_eq!(
            exact(&[f64::MIN_POSITIVE, -tiny]),
            f64::from_bits(f64::MIN_POSITIVE.to_bits() - 1)
        );
        assert_eq!(exact(&[-3.5, 1.25]), -2.25);
        // Ties to even: 2^53 + 1 is halfway between 2^53 and 2^53 + 2.
        let big = 9_007_199_254_740_992.0;
        assert_eq!(exact(&[big, 1.0]), big);
        assert_eq!(exact(&[big, 1.0, 1e-300]), big + 2.0); // sticky bit breaks the tie
        assert_eq!(exact(&[big + 2.0, 1.0]), big + 4.0);
        assert!(exact(&[f64::INFINITY, f64::NEG_INFINITY]).is_nan());
        assert!(exact(&[1.0, f64::NAN]).is_nan());
        assert_eq!(exact(&[f64::INFINITY, 1.0]), f64::INFINITY);
        assert_eq!(exact(&[1.0, -1.0]).to_bits(), 0.0f64.to_bits());
    }

    /// A sum of one value is read back without rounding the limbs: it must be the value
    /// the limbs round to, for every kind of double, also after clears and merges.
    #[test]
    fn one_value_reads_back_as_the_limbs_round() {
        let tiny = f64::from_bits(1);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut values = vec![
            1.0,
            -1.0,
            tiny,
            -tiny,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
            0.1,
            3e-310,
        ];
        for _ in 0..2000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() {
                values.push(v);
            }
        }
        for &v in &values {
            let mut s = ExactSum::new();
            s.add(v);
            let mut rounded = s.clone();
            rounded.count = u32::MAX; // force the limb path
            assert_eq!(s.value().to_bits(), rounded.value().to_bits(), "{v:e}");
            assert_eq!(s.value().to_bits(), v.to_bits(), "{v:e}");
            s.clear();
            s.add(0.0);
            s.add(v);
            assert_eq!(s.value().to_bits(), v.to_bits(), "{v:e} after a clear and a zero");
            let mut t = ExactSum::new();
            t.merge(&s);
            assert_eq!(t.value().to_bits(), v.to_bits(), "{v:e} merged into an empty sum");
        }
        let mut two = ExactSum::new();
        two.add(1.0);
        two.add(-1.0);
        assert_eq!(two.value().to_bits(), 0.0f64.to_bits());
    }

    /// The exact sum of two doubles is their IEEE sum (one correct rounding), whatever
    /// their exponents; and a third value that cancels one of them returns the other.
    #[test]
    fn pairs_round_like_ieee_addition() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..40_000 {
            let a = f64::from_bits(next());
            let b = if next() % 4 == 0 {
                f64::from_bits(next())
            } else {
                // Nearby exponents, where rounding is most often in play.
                let e = ((a.to_bits() >> 52) & 0x7ff) as i64 + (next() % 120) as i64 - 60;
                f64::from_bits((next() & 0x800f_ffff_ffff_ffff) | ((e.clamp(0, 2046) as u64) << 52))
            };
            if !(a.is_finite() && b.is_finite()) {
                continue;
            }
            let want = a + b;
            let got = exact(&[a, b]);
            assert!(
                got == want || (got.is_nan() && want.is_nan()),
                "{a:e} + {b:e}: {got:e} vs {want:e}"
            );
            if (a + b).is_finite() {
                assert_eq!(exact(&[a, b, -a]).to_bits(), (b + 0.0).to_bits(), "{a:e} {b:e}");
            }
        }
    }

    /// Many terms on a common grid of 2^-40: the exact sum is an integer, and Rust's
    /// i128-to-f64 conversion rounds it to nearest-even, as the sum must be.
    #[test]
    fn many_terms_round_once() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for round in 0..300 {
            let terms = 2 + round % 50;
            let mut exact: i128 = 0;
            let mut s = ExactSum::new();
            for _ in 0..terms {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let k = (state >> (11 + round % 40)) as i128 * if state & 1 == 0 { 1 } else { -1 };
                exact += k;
                s.add(k as f64 * (-40f64).exp2());
            }
            let want = exact as f64 * (-40f64).exp2();
            assert_eq!(s.value().to_bits(), (want + 0.0).to_bits(), "round {round}");
        }
    }

    #[test]
    fn grouping_does_not_matter() {
        let v: Vec<f64> = (0..5000)
            .map(|i| {
                ((i * 7919) % 1013) as f64 * 1.1e-3 * if i % 3 == 0 { -1.0 } else { 1.0 } * 10f64.powi(i % 40 - 20)
            })
            .collect();
        let whole = exact(&v);
        for parts in [1, 2, 3, 7, 64] {
            let mut total = [0i64; LIMBS];
            for chunk in v.chunks(v.len().div_ceil(parts)) {
                let mut s = ExactSum::new();
                s.add_all(chunk);
                for (t, l) in total.iter_mut().zip(s.limbs()) {
                    *t += l;
                }
            }
            assert_eq!(
                ExactSum::from_limbs(&total).value().to_bits(),
                whole.to_bits(),
                "{parts} parts"
            );
        }
        let mut rev = v.clone();
        rev.reverse();
        assert_eq!(exact(&rev).to_bits(), whole.to_bits());
    }

    #[test]
    fn shard_ranges_cover_on_chunk_boundaries() {
        for (n, parts) in [(0, 3), (10, 1), (10, 2), (5 * CHUNK_AGENTS + 7, 3), (9_000, 5)] {
            let r = shard_ranges(n, parts);
            assert_eq!(r.len(), parts);
            assert_eq!(r[0].start, 0);
            assert_eq!(r[parts - 1].end, n);
            for w in r.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            assert!(r.iter().all(|r| r.start % CHUNK_AGENTS == 0 || r.start == n));
        }
    }

    #[test]
    fn thread_group_reduces() {
        let g = ThreadGroup::new(3);
        let out: Vec<(Vec<i64>, Vec<f64>)> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|p| {
                    let g = g.clone();
                    s.spawn(move || {
                        let mut last = (Vec::new(), Vec::new());
                        for round in 0..50i64 {
                            let mut a = vec![p as i64 + round, 1];
                            g.sum_i64(&mut a);
                            let mut b = vec![p as f64, -(round as f64)];
                            g.max_f64(&mut b);
                            last = (a, b);
                        }
                        last
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (a, b) in out {
            assert_eq!(a, vec![3 + 3 * 49, 3]);
            assert_eq!(b, vec![2.0, -49.0]);
        }
    }

    #[test]
    fn gather_puts_every_shards_bits_in_shard_order_on_shard_0() {
        let g = ThreadGroup::new(3);
        // Uneven counts, an empty shard, and values whose bits must survive (-0.0, NaN payload).
        let counts = [2usize, 0, 3];
        let values = [
            -0.0,
            1.5,
            f64::from_bits(0x7ff8_0000_0000_0001),
            f64::MIN_POSITIVE,
            -7.25,
        ];
        let out: Vec<Option<Vec<f64>>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|p| {
                    let g = g.clone();
                    s.spawn(move || {
                        let start: usize = counts[..p].iter().sum();
                        g.gather_f64(p, &values[start..start + counts[p]], &counts)
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let first = out[0].as_ref().expect("shard 0 gets the values");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        assert_eq!(bits(first), bits(&values));
        assert!(out[1].is_none() && out[2].is_none());
    }
}
