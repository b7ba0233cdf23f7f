//! The engine against a literal, naive transcription of docs/model.md sections 2 and 4: scalar
//! loops, one agent and resource at a time, no chunks, no fusion. Every demand and average
//! must be bit-identical, for every algorithm without randomness, every delay, with
//! per-agent parameters, and through the non-separable (precomputed) path as well.

mod common;

use aimd_core::{
    Agents, Algorithm, Averaging, ChangeKind, Channel, Columns, ColumnsMut, Cost, CostModel, CustomCost, Engine,
    ExtraDelay, Gradient, Loss, PopulationChange, PopulationSchedule, Resource, RunConfig, Scenario, SeparableCost,
    SeparablePolynomial, Term,
};
use proptest::prelude::*;
use std::ops::Range;
use std::sync::Arc;

/// History of one run: `x[k][i][j]`, `xbar[k][i][j]`, events per resource.
type History = (Vec<Vec<Vec<f64>>>, Vec<Vec<Vec<f64>>>, Vec<u64>);

/// A direct transcription of docs/model.md. `alpha[i][j]`, `beta[i][j]`.
struct Reference<'a> {
    f: &'a SeparablePolynomial,
    res: &'a [Resource],
    alpha: Vec<Vec<f64>>,
    beta: Vec<Vec<f64>>,
    algorithm: Algorithm,
    delay: usize,
    population: PopulationSchedule,
    /// Extra feedback delay per agent (empty: none).
    extra: Vec<usize>,
    averaging: Averaging,
    /// Whether the engine sees the costs through the custom (precomputed) path, which
    /// divides the gradient by the average.
    hidden: bool,
}

impl Reference<'_> {
    fn run(&self, steps: usize) -> History {
        let n = self.f.n_agents();
        let m = self.res.len();
        let mut x = vec![vec![0.0; m]; n];
        let mut xbar = vec![vec![0.0; m]; n];
        let mut sent_bits: Vec<Vec<bool>> = Vec::new();
        let mut events = vec![0u64; m];
        let mut hx = vec![x.clone()];
        let mut hxbar = vec![xbar.clone()];
        let mut active = vec![true; n];
        for &a in &self.population.absent_at_start {
            active[a] = false;
        }
        let mut born = vec![0usize; n];
        // Own-life demand history, for the sliding window.
        let mut life: Vec<Vec<Vec<f64>>> = vec![vec![vec![0.0]; m]; n];
        let mut changes = self.population.changes.clone();
        changes.sort_by_key(|c| c.step); // stable: same-step changes keep their order
        for k in 0..steps {
            // The control unit observes x(k) and sends S(k+1).
            let bits: Vec<bool> = (0..m)
                .map(|j| {
                    let total: f64 = (0..n).map(|i| x[i][j]).sum();
                    total > self.res[j].threshold * self.res[j].capacity
                })
                .collect();
            for j in 0..m {
                events[j] += u64::from(bits[j]);
            }
            sent_bits.push(bits);
            let old_xbar = xbar.clone();
            for i in (0..n).filter(|&i| active[i]) {
                let age = (k - born[i]) as f64;
                // With delay d (plus the agent's extra delay e), the bit acting on k -> k+1
                // was computed from x(k - d - e).
                let lag = self.delay + self.extra.get(i).copied().unwrap_or(0);
                let acting: Vec<bool> = if k >= lag {
                    sent_bits[k - lag].clone()
                } else {
                    vec![false; m]
                };
                for j in 0..m {
                    let xn = if acting[j] {
                        self.back_off(i, j, x[i][j], old_xbar[i][j])
                    } else {
                        x[i][j] + self.alpha[i][j]
                    };
                    x[i][j] = xn;
                    xbar[i][j] = self.average(age, old_xbar[i][j], xn, &mut life[i][j], k);
                }
            }
            // Joins and leaves of step k+1 act on x(k+1), before anyone sees it.
            for c in changes.iter().filter(|c| c.step == k as u64 + 1) {
                let i = c.agent;
                active[i] = c.kind == ChangeKind::Join;
                x[i] = vec![0.0; m];
                if c.kind == ChangeKind::Join {
                    born[i] = k + 1;
                    xbar[i] = vec![0.0; m];
                    life[i] = vec![vec![0.0]; m];
                }
            }
            hx.push(x.clone());
            hxbar.push(xbar.clone());
        }
        (hx, hxbar, events)
    }

    /// Agent `i`'s demand `x` of resource `j` after it heard an event, at its average `xbar`
    /// of the step before.
    fn back_off(&self, i: usize, j: usize, x: f64, xbar: f64) -> f64 {
        match self.algorithm {
            Algorithm::Classic => self.beta[i][j] * x,
            _ => {
                let g = self.f.piece_derivative(i, j, xbar);
                // Separable costs whose powers are integers >= 2 take f'(x)/x
                // as a polynomial, without the division (and its rounding).
                let ratio = (!self.hidden).then(|| self.f.piece_ratio(i, j, xbar)).flatten();
                let raw = if let Some(r) = ratio {
                    self.res[j].gamma_norm * r
                } else if xbar > 0.0 {
                    self.res[j].gamma_norm * g / xbar
                } else {
                    self.f
                        .piece_ratio_at_zero(i, j)
                        .map_or(1.0, |r| self.res[j].gamma_norm * r)
                };
                let lam = raw.clamp(0.0, 1.0);
                (lam * self.beta[i][j] + 1.0 - lam) * x
            }
        }
    }

    /// The new average of an agent of age `age` from its old average `old` and new demand
    /// `xn` in the step from `k` to `k + 1` (`life`: its own demands so far, for the window).
    fn average(&self, age: f64, old: f64, xn: f64, life: &mut Vec<f64>, k: usize) -> f64 {
        match self.averaging {
            // Times the reciprocal of age + 2, as the engine rounds (it computes
            // the reciprocal once per step instead of dividing every element).
            Averaging::Full => ((age + 1.0) * old + xn) * (1.0 / (age + 2.0)),
            Averaging::Exponential { weight } => {
                let w = weight.max(1.0 / (age + 2.0));
                old + w * (xn - old)
            }
            Averaging::Window { steps } => {
                life.push(xn);
                window_mean(life, steps, (k + 1) % steps)
            }
            _ => unreachable!(),
        }
    }
}

/// The mean of two groups of samples from their means and sizes, kept between the two.
fn merge(ma: f64, na: f64, mb: f64, nb: f64) -> f64 {
    if na <= 0.0 {
        return mb;
    }
    if nb <= 0.0 {
        return ma;
    }
    let m = ma + (mb - ma) * (nb / (na + nb));
    m.max(ma.min(mb)).min(ma.max(mb))
}

/// The sliding-window mean of the last `w` samples of an agent's life `h` (newest last)
/// at a step whose sample went to ring slot `slot = t mod w`, in the engine's order of
/// operations (the window is never a running sum, which would drift). Every `w`
/// steps, at the anchor (`slot = w - 1`), the window's samples are merged from the newest
/// backwards; between anchors, the samples since the anchor are merged in arrival order
/// and then with those older ones still in the window (merged newest-first at the anchor).
fn window_mean(h: &[f64], w: usize, slot: usize) -> f64 {
    let backwards = |old: &[f64]| {
        let mut suffix = 0.0;
        for (q, &x) in old.iter().enumerate().rev() {
            suffix = merge(x, 1.0, suffix, (old.len() - 1 - q) as f64);
        }
        suffix
    };
    let in_window = &h[h.len() - h.len().min(w)..];
    if slot + 1 == w {
        return backwards(in_window);
    }
    let (old, new) = in_window.split_at(in_window.len() - h.len().min(slot + 1));
    let mut since_anchor = 0.0;
    for (q, &x) in new.iter().enumerate() {
        since_anchor = merge(since_anchor, q as f64, x, 1.0);
    }
    merge(backwards(old), old.len() as f64, since_anchor, new.len() as f64)
}

/// The same separable costs, hidden behind the custom-cost slot so the engine takes its
/// precomputed (non-separable) path.
struct Hidden(Arc<SeparablePolynomial>);

impl Cost for Hidden {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> aimd_core::Result<()> {
        self.0.cost_block(agents, x, out)
    }
}

impl Gradient for Hidden {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, out: ColumnsMut<'_>) -> aimd_core::Result<()> {
        self.0.gradient_block(agents, x, out)
    }
    fn gradient_ratio_at_zero(&self, agent: usize, resource: usize, x: Columns<'_>) -> Option<f64> {
        self.0.gradient_ratio_at_zero(agent, resource, x)
    }
}

impl CustomCost for Hidden {
    fn n_agents(&self) -> usize {
        self.0.n_agents()
    }
    fn n_resources(&self) -> usize {
        self.0.n_resources()
    }
}

#[derive(Debug, Clone)]
struct Case {
    n: usize,
    resources: Vec<Resource>,
    terms: Vec<Term>,
    alpha: Option<Vec<f64>>,
    beta: Option<Vec<f64>>,
    delay: usize,
    algorithm: Algorithm,
    steps: usize,
    population: PopulationSchedule,
    channel: Channel,
    averaging: Averaging,
}

fn check(case: &Case, hidden: bool) {
    let m = case.resources.len();
    let n = case.n;
    let f = SeparablePolynomial::from_terms(n, m, &case.terms).unwrap();
    let per = |v: &Option<Vec<f64>>, common: &dyn Fn(usize) -> f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..m).map(|j| v.as_ref().map_or(common(j), |v| v[i * m + j])).collect())
            .collect()
    };
    let reference = Reference {
        f: &f,
        res: &case.resources,
        alpha: per(&case.alpha, &|j| case.resources[j].alpha),
        beta: per(&case.beta, &|j| case.resources[j].beta),
        algorithm: case.algorithm,
        delay: case.delay,
        population: case.population.clone(),
        extra: match &case.channel.extra_delay {
            ExtraDelay::PerAgent { steps } => steps.clone(),
            _ => Vec::new(),
        },
        averaging: case.averaging,
        hidden,
    };
    let (hx, hxbar, events) = reference.run(case.steps);
    let f = Arc::new(f);
    let mut agents = if hidden {
        Agents::custom(Arc::new(Hidden(f.clone()))).unwrap()
    } else {
        Agents::new(CostModel::Separable(f))
    };
    if let Some(a) = &case.alpha {
        agents = agents.with_alpha(a.clone()).unwrap();
    }
    if let Some(b) = &case.beta {
        agents = agents.with_beta(b.clone()).unwrap();
    }
    let scenario = Arc::new(Scenario::new(case.resources.clone(), agents).unwrap());
    let mut config = RunConfig::new(case.algorithm, case.steps as u64);
    config.delay = case.delay;
    config.optimum = None;
    config.population = case.population.clone();
    config.channel = case.channel.clone();
    config.averaging = case.averaging;
    let mut engine = Engine::new(scenario, &config).unwrap();
    for k in 1..=case.steps {
        engine.step().unwrap();
        for i in 0..n {
            for j in 0..m {
                assert_eq!(
                    engine.demand()[j * n + i],
                    hx[k][i][j],
                    "x, step {k}, agent {i}, resource {j}"
                );
                assert_eq!(
                    engine.average()[j * n + i],
                    hxbar[k][i][j],
                    "xbar, step {k}, agent {i}, resource {j}"
                );
            }
        }
    }
    assert_eq!(engine.events(), &events[..]);
}

/// A channel the reference can follow: per-agent extra delays, and a loss model that loses
/// nothing (which still takes the engine's faulty-channel path).
fn channel(late: &Option<Vec<usize>>, lossless: bool) -> Channel {
    Channel {
        loss: if lossless {
            Loss::Independent { p: 0.0 }
        } else {
            Loss::None
        },
        extra_delay: late
            .clone()
            .map_or(ExtraDelay::None, |steps| ExtraDelay::PerAgent { steps }),
    }
}

/// A consistent schedule from random (agent, step, starts-absent) triples: each named agent
/// either starts absent and joins at its step, or leaves at it; some rejoin later.
fn schedule(n: usize, churn: &[(usize, u64, bool)]) -> PopulationSchedule {
    let mut s = PopulationSchedule::default();
    let mut seen = vec![false; n];
    for &(agent, step, absent) in churn {
        if std::mem::replace(&mut seen[agent], true) {
            continue;
        }
        if absent {
            s = s.join_at(step, [agent]);
        } else {
            s = s.leave_at(step, [agent]);
            s.changes.push(PopulationChange {
                step: step + 7,
                agent,
                kind: ChangeKind::Join,
            });
        }
    }
    s
}

fn case_strategy() -> impl Strategy<Value = Case> {
    (
        1usize..12,
        1usize..4,
        0usize..4,
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_flat_map(|(n, m, delay, classic, per_alpha, per_beta)| {
            let resources = prop::collection::vec(
                (0.5f64..20.0, 0.001f64..0.2, 0.0f64..0.95, 0.001f64..2.0, 0.5f64..=1.0),
                m,
            );
            let powers = prop::sample::select(vec![1.5, 2.0, 2.5, 3.0, 4.0, 6.0, 7.0]);
            let terms = prop::collection::vec((0.1f64..30.0, powers, 0.0f64..5.0), n * m);
            let alpha = prop::collection::vec(0.001f64..0.2, n * m);
            let beta = prop::collection::vec(0.0f64..0.95, n * m);
            let churn = prop::collection::vec((0usize..n, 1u64..200, any::<bool>()), 0..4);
            let late = prop::option::of(prop::collection::vec(0usize..4, n));
            (resources, terms, alpha, beta, 20usize..200, churn, late, any::<bool>()).prop_map(
                move |(res, terms, alpha, beta, steps, churn, late, lossless)| {
                    let mut t = Vec::new();
                    for (k, &(c, p, lin)) in terms.iter().enumerate() {
                        let (i, j) = (k / m, k % m);
                        // One strictly convex term per pair, sometimes a linear one beside it.
                        t.push(Term {
                            agent: i,
                            resource: j,
                            coef: c,
                            power: p,
                        });
                        if lin > 2.5 {
                            t.push(Term {
                                agent: i,
                                resource: j,
                                coef: lin,
                                power: 1.0,
                            });
                        }
                    }
                    let resources = res
                        .iter()
                        .enumerate()
                        .map(|(j, &(c, a, b, g, th))| {
                            Resource::new(format!("r{j}"), c, a, b, g)
                                .unwrap()
                                .with_threshold(th)
                                .unwrap()
                        })
                        .collect();
                    Case {
                        n,
                        resources,
                        terms: t,
                        alpha: per_alpha.then(|| alpha.clone()),
                        beta: per_beta.then(|| beta.clone()),
                        delay,
                        algorithm: if classic {
                            Algorithm::Classic
                        } else {
                            Algorithm::Deterministic
                        },
                        steps,
                        population: schedule(n, &churn),
                        channel: channel(&late, lossless),
                        averaging: [
                            Averaging::Full,
                            Averaging::Window { steps: 1 + steps % 30 },
                            Averaging::Exponential { weight: 0.05 },
                        ][(n + steps) % 3],
                    }
                },
            )
        })
}

proptest! {
    #![proptest_config(common::proptest_config(
        concat!(env!("CARGO_MANIFEST_DIR"), "/proptest-regressions/engine_reference.txt"),
        64,
    ))]

    #[test]
    fn engine_equals_reference(case in case_strategy()) {
        check(&case, false);
    }

    #[test]
    fn precomputed_path_equals_reference(case in case_strategy()) {
        check(&case, true);
    }
}

#[test]
fn paper_population_equals_reference_for_each_delay() {
    let t = aimd_core::Tourist::generate(60, 5).unwrap();
    for delay in [0, 1, 2, 5] {
        for algorithm in [Algorithm::Deterministic, Algorithm::Classic] {
            let case = Case {
                n: 60,
                resources: Resource::paper(),
                terms: t.terms(),
                alpha: None,
                beta: None,
                delay,
                algorithm,
                steps: 600,
                population: PopulationSchedule::default(),
                channel: Channel::default(),
                averaging: Averaging::Full,
            };
            check(&case, false);
        }
    }
}

#[test]
fn large_population_crosses_chunks_and_threads() {
    // 9,000 agents: several chunks and the parallel path.
    let t = aimd_core::Tourist::generate(9_000, 11).unwrap();
    let resources = Resource::paper()
        .into_iter()
        .map(|mut r| {
            r.capacity *= 150.0;
            r
        })
        .collect();
    let case = Case {
        n: 9_000,
        resources,
        terms: t.terms(),
        alpha: None,
        beta: None,
        delay: 1,
        algorithm: Algorithm::Deterministic,
        steps: 40,
        population: PopulationSchedule::default(),
        channel: Channel::default(),
        averaging: Averaging::Full,
    };
    check(&case, false);
    // Agents leaving and joining across chunk boundaries, on the parallel path.
    let churned = Case {
        population: PopulationSchedule::default()
            .leave_at(12, (0..9_000).step_by(7))
            .join_at(20, [2047, 2048, 8999]),
        ..case.clone()
    };
    check(&churned, false);
    // Late agents across chunks, on the parallel path, through the non-separable path too.
    let late = Case {
        channel: channel(&Some((0..9_000).map(|i| i % 5).collect()), true),
        ..case
    };
    let late = Case { steps: 60, ..late };
    check(&late, false);
    check(&late, true);
    // Forgetting averages across chunks, with agents leaving and rejoining.
    for averaging in [Averaging::Window { steps: 9 }, Averaging::Exponential { weight: 0.1 }] {
        let forgetting = Case {
            averaging,
            population: PopulationSchedule::default()
                .leave_at(12, [5, 2048, 4100])
                .join_at(30, [7, 8000]),
            ..late.clone()
        };
        check(&forgetting, false);
    }
}
