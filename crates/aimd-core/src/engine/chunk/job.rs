//! A column's and a chunk's update ([`RunJob`], [`ColumnJob`]): the dispatch from the run's
//! settings to the kernel's types, and the kernel operations it runs ([`Increase`],
//! [`BackOff`], the plain step's [`StepOp`]).

use super::arch::*;
use crate::cost::{SeparableCost, SeparablePolynomial};
use crate::engine::channel::ChannelView;
use crate::engine::churn::Churn;
use crate::engine::draws::Draws;
use crate::engine::kernel::{
    self, Ages, AnyClock, AnyHeard, CHUNK, ChunkOut, Clock, Column, Everyone, Ewma, Forgetting, Heard, Held, Param,
    SharedClock, first_non_finite, lane_sum,
};
use crate::engine::lambda::Lambdas;
use crate::engine::workers::Workers;
use crate::model::averaging::Averaging;
use crate::model::config::Algorithm;
use crate::model::resource::Resource;
use rayon::prelude::*;

/// S-AIMD's decrease of one chunk with its draws computed in the loop
/// ([`crate::engine::draws::Stream`]), run by `V4::vectorize`: [`kernel::update`] compiled with
/// AVX-512, whose 64-bit multiply and `u64 -> f64` conversion make the draws cheap (AVX2 has
/// neither: there the fused loop ran slower than filling the draws first). The same bits as
/// the draws filled first: integer arithmetic and a conversion of a 53-bit integer are exact,
/// and every other operation is the same in every copy.
#[cfg(target_arch = "x86_64")]
struct FusedDraws<'b, H, A, D, C> {
    x: &'b mut [f64],
    xbar: &'b mut [f64],
    heard: H,
    alpha: A,
    rule: D,
    clock: C,
}

#[cfg(target_arch = "x86_64")]
impl<H: Heard, A: Param, D: kernel::Decrease, C: Clock> pulp::NullaryFnOnce for FusedDraws<'_, H, A, D, C> {
    type Output = ChunkOut;
    #[inline(always)]
    fn call(self) -> ChunkOut {
        kernel::update(self.x, self.xbar, self.heard, self.alpha, self.rule, self.clock)
    }
}

/// [`FusedDraws`] with the ratios computed strip by strip ([`kernel::update_in_strips`]).
#[cfg(target_arch = "x86_64")]
struct FusedDrawsInStrips<'b, H, A, D, C, F> {
    x: &'b mut [f64],
    xbar: &'b mut [f64],
    heard: H,
    alpha: A,
    rule: D,
    clock: C,
    factors: F,
    buf: &'b mut [f64],
}

#[cfg(target_arch = "x86_64")]
impl<H: Heard, A: Param, D: kernel::Ratios, C: Clock, F: kernel::Factors> pulp::NullaryFnOnce
    for FusedDrawsInStrips<'_, H, A, D, C, F>
{
    type Output = ChunkOut;
    #[inline(always)]
    fn call(self) -> ChunkOut {
        let s = self;
        kernel::update_in_strips(s.x, s.xbar, s.heard, s.alpha, s.rule, s.clock, s.factors, s.buf)
    }
}

/// Per-thread chunk scratch: allocated on a thread's first chunk and reused for every chunk
/// after, so steps never allocate and the scratch stays hot in L1/L2.
#[derive(Default)]
struct Scratch {
    /// Scaling factors, then uniform draws (`CHUNK` each).
    f64s: Vec<f64>,
    /// Which agents of a chunk heard an event (faulty channel only).
    events: Vec<bool>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

/// Additive increase of one chunk, `x += alpha` (see [`Place`]).
struct Increase<'b, A, C> {
    x: &'b mut [f64],
    xbar: &'b mut [f64],
    alpha: A,
    clock: C,
}

impl<A: Param, C: Clock> pulp::WithSimd for Increase<'_, A, C> {
    type Output = ChunkOut;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> ChunkOut {
        kernel::increase(self.x, self.xbar, self.alpha, self.clock)
    }
}

/// The algorithms as the constant of [`BackOff`]: one copy of a back-off per algorithm.
const CLASSIC: u8 = 0;
const DETERMINISTIC: u8 = 1;
const STOCHASTIC: u8 = 2;

/// One chunk in which the agents `heard` back off by algorithm `ALG` (scaling factors into
/// `lambda`, S-AIMD's draws into `u`) and the others add `alpha` (see [`Place`]).
struct BackOff<'j, 'a, 'b, H, A, B, C, const ALG: u8> {
    job: &'j ColumnJob<'a>,
    lo: usize,
    x: &'b mut [f64],
    xbar: &'b mut [f64],
    heard: H,
    alpha: A,
    beta: B,
    clock: C,
    lambda: &'b mut [f64],
    u: &'b mut [f64],
}

impl<H: Heard, A: Param, B: Param, C: Clock, const ALG: u8> pulp::WithSimd for BackOff<'_, '_, '_, H, A, B, C, ALG> {
    type Output = ChunkOut;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> ChunkOut {
        let BackOff {
            job,
            lo,
            x,
            xbar,
            heard,
            alpha,
            beta,
            clock,
            lambda,
            u,
        } = self;
        if ALG == CLASSIC {
            return kernel::update(x, xbar, heard, alpha, kernel::Classic { beta }, clock);
        }
        job.decrease::<H, A, B, C, ALG>(lo, x, xbar, heard, alpha, beta, clock, lambda, u)
    }
}

/// Every column of a plain run's step ([`RunJob::is_plain`]) whose columns are one chunk each,
/// as one [`pulp::WithSimd`] operation: one dispatch into the CPU's copy and one scratch
/// borrow per step instead of one per column (see [`RunJob::one_chunk_step`]), and every
/// kernel in line ([`InLine`]) in that copy, which holds only the increase and the three
/// algorithms' decreases of a common run (a small population's step is a few hundred
/// agent updates: calls per column were a tenth of it).
struct StepOp<'j, 'a, 'b> {
    run: &'j RunJob<'a>,
    step: u64,
    clock: SharedClock,
    bits: &'b [bool],
    x: &'b mut [f64],
    xbar: &'b mut [f64],
    out: &'b mut [ChunkOut],
    scratch: &'b mut Scratch,
}

impl pulp::WithSimd for StepOp<'_, '_, '_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let n = self.run.n;
        let columns = self.x.chunks_exact_mut(n).zip(self.xbar.chunks_exact_mut(n));
        for (j, ((x, xbar), out)) in columns.zip(self.out.iter_mut()).enumerate() {
            let job = ColumnJob {
                run: self.run,
                j,
                event: self.bits[j],
                step: self.step,
                clock: self.clock,
            };
            *out = job.chunk_plain(InLine, x, xbar, self.scratch);
            // A column that fails stops the step there, as column by column.
            if out.bad.is_some() {
                break;
            }
        }
    }
}

/// What every column of a step reads and none writes: the run's settings and the inputs
/// of its agents, borrowed once per step (or block) and shared read-only by every column
/// and chunk. A column adds only its index, its bit and its step ([`ColumnJob`]).
pub(crate) struct RunJob<'a> {
    /// Global index of the engine's first agent: costs, parameters and draws are keyed by
    /// global agent.
    pub offset: usize,
    /// The engine's agents (a column's length).
    pub n: usize,
    /// All agents of the run (the stride of the per-agent parameters' columns).
    pub n_global: usize,
    pub algorithm: Algorithm,
    pub resources: &'a [Resource],
    /// Per-agent `alpha` and `beta` of all global agents, column-major, if set.
    pub alpha: Option<&'a [f64]>,
    pub beta: Option<&'a [f64]>,
    pub separable: Option<&'a SeparablePolynomial>,
    pub lambdas: &'a Lambdas,
    pub draws: &'a Draws,
    pub churn: Option<&'a Churn>,
    /// Set when the channel is not perfect: agents may hear different bits.
    pub channel: Option<ChannelView<'a>>,
    pub averaging: Averaging,
}

impl RunJob<'_> {
    /// Moves every column of the step from `step` (the averages' clock `clock`, the bits
    /// `bits` per resource) when each column is one chunk (`x` and `xbar` are `n x m`,
    /// column-major, with `n <= CHUNK`): the same [`ColumnJob::chunk`] of every column in
    /// order, in one call. Column `j`'s partials go to `out[j]`; a column that finds a
    /// non-finite value stops the step there (the later columns unmoved, their `out` not
    /// written), as the engine's column-by-column pass stops.
    pub(crate) fn one_chunk_step(
        &self,
        step: u64,
        clock: SharedClock,
        bits: &[bool],
        x: &mut [f64],
        xbar: &mut [f64],
        out: &mut [ChunkOut],
    ) {
        debug_assert!(self.n > 0 && self.n <= CHUNK && x.len() == out.len() * self.n);
        let wide = wide().filter(|_| self.is_plain());
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.reserve();
            if let Some(wide) = wide {
                return wide.run(StepOp {
                    run: self,
                    step,
                    clock,
                    bits,
                    x,
                    xbar,
                    out,
                    scratch,
                });
            }
            let columns = x.chunks_exact_mut(self.n).zip(xbar.chunks_exact_mut(self.n));
            for (j, ((x, xbar), out)) in columns.zip(out.iter_mut()).enumerate() {
                let job = ColumnJob {
                    run: self,
                    j,
                    event: bits[j],
                    step,
                    clock,
                };
                *out = job.chunk_clocked(0, x, xbar, scratch);
                // A column that fails stops the step there, as column by column.
                if out.bad.is_some() {
                    break;
                }
            }
        })
    }

    /// Whether the run is the common one: a perfect channel, a fixed population, common
    /// `alpha` and `beta` and full averages. Its chunks then need none of the dispatch on
    /// those settings ([`ColumnJob::chunk_plain`]).
    #[inline(always)]
    fn is_plain(&self) -> bool {
        self.channel.is_none()
            && self.churn.is_none()
            && self.alpha.is_none()
            && self.beta.is_none()
            && matches!(self.averaging, Averaging::Full)
    }
}

impl Scratch {
    /// Room for a chunk's factors and draws: allocated on a thread's first chunk only.
    #[inline(always)]
    fn reserve(&mut self) {
        if self.f64s.len() < 2 * CHUNK {
            self.f64s.resize(2 * CHUNK, 0.0); // once per thread, never again
        }
    }
}

/// One resource column of one step: the run's shared inputs, the column, its bit and its
/// step; shared read-only by all the column's chunks.
pub(crate) struct ColumnJob<'a> {
    pub run: &'a RunJob<'a>,
    pub j: usize,
    pub event: bool,
    pub step: u64,
    /// The averages' clock of a fixed population (its reciprocal computed once per step).
    pub clock: SharedClock,
}

impl ColumnJob<'_> {
    /// Updates the column `x`, `xbar` (the engine's agents) chunk by chunk, each chunk's
    /// partial sums into `parts`, on the calling thread or on `workers`.
    pub fn run(&self, x: &mut [f64], xbar: &mut [f64], parts: &mut [ChunkOut], workers: &Workers) {
        if let [out] = parts {
            // One chunk (a small population): no iterators to set up.
            *out = self.chunk(0, x, xbar);
            return;
        }
        if Workers::parallel(x.len()) {
            let work = || {
                x.par_chunks_mut(CHUNK)
                    .zip(xbar.par_chunks_mut(CHUNK))
                    .zip(parts.par_iter_mut())
                    .enumerate()
                    .for_each(|(c, ((x, a), out))| *out = self.chunk(c, x, a));
            };
            workers.install(work)
        } else {
            for (c, ((x, a), out)) in x
                .chunks_mut(CHUNK)
                .zip(xbar.chunks_mut(CHUNK))
                .zip(parts.iter_mut())
                .enumerate()
            {
                *out = self.chunk(c, x, a);
            }
        }
    }

    /// One chunk: the dispatch on the run's settings, then its kernel, in its specialised
    /// copy where the CPU has AVX2 and the channel is perfect, else in the run-time typed
    /// copy (see the module's header).
    pub(crate) fn chunk(&self, c: usize, x: &mut [f64], xbar: &mut [f64]) -> ChunkOut {
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.reserve();
            self.chunk_clocked(c, x, xbar, scratch)
        })
    }

    /// The one chunk of a plain run's column ([`RunJob::is_plain`]): the branch of
    /// [`chunk_with`](Self::chunk_with) such a run takes (a perfect channel, the step's shared
    /// clock, common parameters, full averages), so the same kernels on the same values, in
    /// line in the plain step's own copy ([`StepOp`]).
    #[inline(always)]
    fn chunk_plain<P: Place>(&self, place: P, x: &mut [f64], xbar: &mut [f64], scratch: &mut Scratch) -> ChunkOut {
        let len = x.len();
        let res = &self.run.resources[self.j];
        if !self.event {
            return place.run(Increase {
                x,
                xbar,
                alpha: res.alpha,
                clock: self.clock,
            });
        }
        let (lambda, u) = scratch.f64s.split_at_mut(CHUNK);
        let (lambda, u) = (&mut lambda[..len], &mut u[..len]);
        self.back_off(place, 0, x, xbar, Everyone, 0.0, res.beta, self.clock, lambda, u)
    }

    /// Chunk `c` in the copy it takes, with the averages' clock of its agents: the step's
    /// shared clock for a fixed population, each agent's own age where agents come and go.
    fn chunk_clocked(&self, c: usize, x: &mut [f64], xbar: &mut [f64], scratch: &mut Scratch) -> ChunkOut {
        let Some(wide) = wide().filter(|_| self.run.channel.is_none()) else {
            return self.chunk_any(c, x, xbar, scratch);
        };
        match self.run.churn {
            None => self.chunk_averaged(wide, c, x, xbar, self.clock, scratch),
            Some(ch) => self.chunk_averaged(wide, c, x, xbar, ch.clock(self.step, c * CHUNK, x.len()), scratch),
        }
    }

    #[inline]
    fn chunk_averaged<C: Clock>(
        &self,
        wide: Wide,
        c: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        clock: C,
        scratch: &mut Scratch,
    ) -> ChunkOut {
        match self.run.averaging {
            Averaging::Full => self.chunk_with(wide, c, x, xbar, clock, scratch),
            Averaging::Exponential { weight } => {
                self.chunk_with(wide, c, x, xbar, Ewma { inner: clock, weight }, scratch)
            }
            // The window pass sets the averages once the demands have moved.
            Averaging::Window { .. } => self.chunk_with(wide, c, x, xbar, Held { inner: clock }, scratch),
        }
    }

    /// A chunk on a perfect channel in its specialised copy: everyone heard the event or
    /// nobody did; common parameters stay scalars so the loops vectorise.
    #[inline]
    fn chunk_with<C: Clock>(
        &self,
        wide: Wide,
        c: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        clock: C,
        scratch: &mut Scratch,
    ) -> ChunkOut {
        let lo = c * CHUNK;
        let len = x.len();
        let (lambda, u) = scratch.f64s.split_at_mut(CHUNK);
        let (lambda, u) = (&mut lambda[..len], &mut u[..len]);
        let res = &self.run.resources[self.j];
        let (alpha_col, beta_col) = self.parameters(lo, len);
        match (self.event, alpha_col, beta_col) {
            (false, None, _) => wide.run(Increase {
                x,
                xbar,
                alpha: res.alpha,
                clock,
            }),
            (false, Some(alpha), _) => wide.run(Increase { x, xbar, alpha, clock }),
            (true, _, None) => self.back_off(wide, lo, x, xbar, Everyone, 0.0, res.beta, clock, lambda, u),
            (true, _, Some(b)) => self.back_off(wide, lo, x, xbar, Everyone, 0.0, b, clock, lambda, u),
        }
    }

    /// The per-agent `alpha` and `beta` of the chunk of `len` agents from local agent `lo`,
    /// where the scenario sets them (the columns hold all global agents).
    #[inline(always)]
    fn parameters(&self, lo: usize, len: usize) -> (Option<&[f64]>, Option<&[f64]>) {
        let run = self.run;
        let at = self.j * run.n_global + run.offset + lo;
        (run.alpha.map(|a| &a[at..at + len]), run.beta.map(|b| &b[at..at + len]))
    }

    /// A chunk in the run-time typed copy ([`Baseline`]): any channel, population, averaging
    /// and parameters, who heard the event decided agent by agent behind a faulty channel.
    fn chunk_any(&self, c: usize, x: &mut [f64], xbar: &mut [f64], scratch: &mut Scratch) -> ChunkOut {
        let lo = c * CHUNK;
        let len = x.len();
        let (lambda, u) = scratch.f64s.split_at_mut(CHUNK);
        let (lambda, u) = (&mut lambda[..len], &mut u[..len]);
        let res = &self.run.resources[self.j];
        let (alpha_col, beta_col) = self.parameters(lo, len);
        let alpha = alpha_col.map_or(Column::Common(res.alpha), Column::PerAgent);
        let beta = beta_col.map_or(Column::Common(res.beta), Column::PerAgent);
        let ages = match self.run.churn {
            None => Ages::Shared(self.clock),
            Some(ch) => Ages::PerAgent(ch.clock(self.step, lo, len)),
        };
        let forgetting = match self.run.averaging {
            Averaging::Full => Forgetting::Full,
            Averaging::Exponential { weight } => Forgetting::Exponential(weight),
            Averaging::Window { .. } => Forgetting::Held,
        };
        let clock = AnyClock { ages, forgetting };
        let Some(ch) = self.run.channel else {
            if !self.event {
                return Baseline.run(Increase { x, xbar, alpha, clock });
            }
            return self.back_off(Baseline, lo, x, xbar, AnyHeard::Everyone, alpha, beta, clock, lambda, u);
        };
        let events = &mut scratch.events;
        if events.len() < CHUNK {
            events.resize(CHUNK, false); // once per thread
        }
        let events = &mut events[..len];
        let lost = ch.hear(self.j, self.step, lo, clock, events, u);
        let mut out = if events.iter().any(|&e| e) {
            self.back_off(
                Baseline,
                lo,
                x,
                xbar,
                AnyHeard::Each(&events[..]),
                alpha,
                beta,
                clock,
                lambda,
                u,
            )
        } else {
            Baseline.run(Increase { x, xbar, alpha, clock })
        };
        out.lost = lost;
        out
    }

    /// The raw scaling factors of the chunk's agents at their current averages, where they
    /// are not a ratio column of the cost ([`ColumnJob::back_off_in_strips`]): the gradients
    /// divided by the averages into `buf` for separable costs, the precomputed buffer
    /// otherwise. A non-finite gradient is the chunk's error.
    #[inline(always)]
    fn lambdas<'s>(&'s self, lo: usize, xbar: &[f64], buf: &'s mut [f64]) -> Result<&'s [f64], ChunkOut> {
        let len = buf.len();
        let gamma_norm = self.run.resources[self.j].gamma_norm;
        match (self.run.separable, self.run.lambdas.column(self.j)) {
            (Some(sep), _) => {
                let g = self.run.offset + lo;
                sep.partial_column(self.j, g..g + len, xbar, buf);
                // A sum of finite values may overflow: only a non-finite value stops the step.
                let bad = if lane_sum(buf).is_finite() {
                    None
                } else {
                    first_non_finite(buf, "gradient")
                };
                if bad.is_some() {
                    return Err(ChunkOut {
                        bad,
                        ..ChunkOut::default()
                    });
                }
                kernel::scaling_factors(gamma_norm, xbar, buf, |i| sep.piece_ratio_at_zero(g + i, self.j));
                Ok(buf)
            }
            (None, Some(col)) => Ok(col.chunk(lo, len)),
            (None, None) => unreachable!("scaling factors are precomputed for non-separable costs"),
        }
    }

    /// A chunk in which the agents `heard` back off by the run's algorithm (scaling factors
    /// into `lambda`, S-AIMD's draws into `u`) and the others add `alpha`: the algorithm's own
    /// [`BackOff`], run where `place` says.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn back_off<P: Place, H: Heard, A: Param, B: Param, C: Clock>(
        &self,
        place: P,
        lo: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        heard: H,
        alpha: A,
        beta: B,
        clock: C,
        lambda: &mut [f64],
        u: &mut [f64],
    ) -> ChunkOut {
        macro_rules! back_off {
            ($alg:ident) => {
                place.run(BackOff::<H, A, B, C, $alg> {
                    job: self,
                    lo,
                    x,
                    xbar,
                    heard,
                    alpha,
                    beta,
                    clock,
                    lambda,
                    u,
                })
            };
        }
        match self.run.algorithm {
            Algorithm::Classic => back_off!(CLASSIC),
            Algorithm::Deterministic => back_off!(DETERMINISTIC),
            Algorithm::Stochastic => back_off!(STOCHASTIC),
        }
    }

    /// D-AIMD's or S-AIMD's back-off (`ALG`) of a chunk, the body of its [`BackOff`]: the
    /// ratios strip by strip where the cost gives them as a polynomial, else the scaling
    /// factors of the whole chunk first.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn decrease<H: Heard, A: Param, B: Param, C: Clock, const ALG: u8>(
        &self,
        lo: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        heard: H,
        alpha: A,
        beta: B,
        clock: C,
        lambda: &mut [f64],
        u: &mut [f64],
    ) -> ChunkOut {
        if let Some(sep) = self.run.separable.filter(|sep| sep.has_ratio_column(self.j)) {
            let factors = RatioStrips {
                sep,
                j: self.j,
                first: self.run.offset + lo,
            };
            return self
                .back_off_in_strips::<H, A, B, C, ALG>(lo, x, xbar, heard, alpha, beta, clock, factors, lambda, u);
        }
        let lambda = match self.lambdas(lo, xbar, lambda) {
            Ok(l) => l,
            Err(bad) => return bad,
        };
        // The factors are scaled and checked already.
        let (gamma, check) = (1.0, false);
        if ALG == DETERMINISTIC {
            kernel::update(
                x,
                xbar,
                heard,
                alpha,
                kernel::Deterministic {
                    lambda,
                    gamma,
                    beta,
                    check,
                },
                clock,
            )
        } else {
            let first = self.run.offset + lo;
            #[cfg(target_arch = "x86_64")]
            if Self::fuses::<H, B, C>()
                && let Some((simd, uniform)) = self.streamed_draws(x.len(), first)
            {
                let rule = kernel::Stochastic {
                    lambda,
                    gamma,
                    uniform,
                    beta,
                    check,
                };
                return simd.vectorize(FusedDraws {
                    x,
                    xbar,
                    heard,
                    alpha,
                    rule,
                    clock,
                });
            }
            self.run.draws.fill_uniform(self.step, self.j, first, u);
            let rule = kernel::Stochastic {
                lambda,
                gamma,
                uniform: &u[..],
                beta,
                check,
            };
            kernel::update(x, xbar, heard, alpha, rule, clock)
        }
    }

    /// Whether S-AIMD's back-off with these kernel types may compute its draws in the loop
    /// ([`streamed_draws`](Self::streamed_draws)): only where every agent is present and
    /// hears the same bit and `beta` is common (a fixed population on a perfect channel, the
    /// large runs the fused loop was measured on). Each type set that may is one more AVX-512
    /// copy of the decrease (about 50 KB of machine code and its compile time), for about 5%
    /// at 10^5 agents on a CPU that has AVX-512; the other paths fill their draws first.
    /// A constant per type set, so the copies it rules out are never compiled.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    const fn fuses<H: Heard, B: Param, C: Clock>() -> bool {
        H::SAME_FOR_ALL && C::ALL_PRESENT && B::COMMON
    }

    /// S-AIMD's draws of a chunk of `len` agents from global agent `first` computed inside the
    /// decrease's loop, and the AVX-512 copy to run that loop in: for a full chunk
    /// ([`FUSED_DRAWS_MIN`]) on a CPU with AVX-512 DQ/VL, unless the tests hold every chunk
    /// to the baseline copy; else `None`, and the draws are filled first.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn streamed_draws(&self, len: usize, first: usize) -> Option<(pulp::x86::V4, crate::engine::draws::Stream)> {
        if len < FUSED_DRAWS_MIN || matches!(arch(), pulp::Arch::Scalar) {
            return None;
        }
        self.run.draws.stream(self.step, self.j, first)
    }

    /// [`ColumnJob::back_off`] where the cost gives `f'(x)/x` straight from its polynomial (no
    /// division and no special case at `x = 0`): the ratios strip by strip
    /// ([`kernel::update_in_strips`]) into `lambda`, `Gamma * ratio` and the ratios'
    /// finiteness check in the decrease (S-AIMD's draws into `u`, or computed in the loop).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn back_off_in_strips<H: Heard, A: Param, B: Param, C: Clock, const ALG: u8>(
        &self,
        lo: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        heard: H,
        alpha: A,
        beta: B,
        clock: C,
        factors: RatioStrips<'_>,
        lambda: &mut [f64],
        u: &mut [f64],
    ) -> ChunkOut {
        let gamma = self.run.resources[self.j].gamma_norm;
        if ALG == DETERMINISTIC {
            let rule = kernel::Deterministic {
                lambda: &[],
                gamma,
                beta,
                check: true,
            };
            return kernel::update_in_strips(x, xbar, heard, alpha, rule, clock, factors, lambda);
        }
        let first = self.run.offset + lo;
        #[cfg(target_arch = "x86_64")]
        if Self::fuses::<H, B, C>()
            && let Some((simd, uniform)) = self.streamed_draws(x.len(), first)
        {
            let rule = kernel::Stochastic {
                lambda: &[],
                gamma,
                uniform,
                beta,
                check: true,
            };
            return simd.vectorize(FusedDrawsInStrips {
                x,
                xbar,
                heard,
                alpha,
                rule,
                clock,
                factors,
                buf: lambda,
            });
        }
        self.run.draws.fill_uniform(self.step, self.j, first, u);
        let rule = kernel::Stochastic {
            lambda: &[],
            gamma,
            uniform: &u[..],
            beta,
            check: true,
        };
        kernel::update_in_strips(x, xbar, heard, alpha, rule, clock, factors, lambda)
    }
}

/// The ratios `f'(x)/x` of a separable cost whose ratio is a polynomial, as the
/// [`kernel::Factors`] of a chunk whose first agent is global agent `first`.
#[derive(Clone, Copy)]
struct RatioStrips<'a> {
    sep: &'a SeparablePolynomial,
    j: usize,
    first: usize,
}

impl kernel::Factors for RatioStrips<'_> {
    #[inline(always)]
    fn fill(self, lo: usize, xbar: &[f64], out: &mut [f64]) {
        let g = self.first + lo;
        let done = self.sep.ratio_column(self.j, g..g + out.len(), xbar, out);
        debug_assert!(done, "a ratio column was promised");
    }
}
