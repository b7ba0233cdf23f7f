//! A run split into shards (contiguous ranges of agents on chunk boundaries, each its own
//! engine, their partial sums combined exactly at every step) gives bit for bit the
//! demands, averages, events, counters and records of the same run in one engine: with
//! 1, 2, 3 and 5 shards, for every algorithm, with churn, a lossy and late channel,
//! forgetting averages, the integral controller and a cost that couples resources.

use aimd_core::{
    Agents, Algorithm, Averaging, Channel, ControlPolicy, CostModel, CoupledQuadratic, Engine, ExactSum, ExtraDelay,
    Loss, OptimumMethod, PopulationSchedule, Record, Resource, RunConfig, Scenario, SeparablePolynomial, Shard, Term,
    ThreadGroup, optimum, record, shard_ranges,
};
use std::sync::Arc;

mod common;

/// What a run leaves behind, in global agent order.
#[derive(Debug, PartialEq)]
struct Outcome {
    demand: Vec<u64>,
    average: Vec<u64>,
    totals: Vec<Vec<u64>>,
    events: Vec<u64>,
    bits_lost: Vec<u64>,
    clamped: Vec<u64>,
    thresholds: Vec<u64>,
    records: Vec<String>,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Records compared through their bits (Debug prints every digit of an f64).
fn show(r: &Record) -> String {
    format!("{r:?}")
}

/// The splits the issue asks for: 1 (through the group), 2, 3 and 5 shards.
const ALL: [usize; 4] = [1, 2, 3, 5];
const STEPS: u64 = 40;
const EVERY: u64 = 20;

fn drive(engine: &mut Engine) -> (Vec<Vec<u64>>, Vec<String>) {
    let mut totals = Vec::new();
    let mut records = Vec::new();
    for k in 1..=STEPS {
        engine.step().unwrap();
        totals.push(bits(engine.total_demand()));
        if k % EVERY == 0 {
            records.push(show(&record(engine, None, None).unwrap()));
        }
    }
    (totals, records)
}

fn whole(s: &Arc<Scenario>, c: &RunConfig) -> Outcome {
    let mut e = Engine::new(s.clone(), c).unwrap();
    let (totals, records) = drive(&mut e);
    Outcome {
        demand: bits(e.demand()),
        average: bits(e.average()),
        totals,
        events: e.events().to_vec(),
        bits_lost: e.bits_lost().to_vec(),
        clamped: e.lambda_clamped().to_vec(),
        thresholds: bits(e.thresholds()),
        records,
    }
}

fn split(s: &Arc<Scenario>, c: &RunConfig, parts: usize) -> Outcome {
    let (n, m) = (s.n_agents(), s.n_resources());
    let shards: Vec<(Engine, Vec<Vec<u64>>, Vec<String>)> = common::in_shards(n, parts, |_, shard| {
        let mut e = Engine::new_shard(s.clone(), c, shard).unwrap();
        let (totals, records) = drive(&mut e);
        (e, totals, records)
    });
    let (first, totals, records) = &shards[0];
    for (e, t, r) in &shards[1..] {
        // Every shard sees the same totals, counters and records.
        assert_eq!(t, totals);
        assert_eq!(r, records);
        assert_eq!(e.events(), first.events());
        assert_eq!(e.bits_lost(), first.bits_lost());
        assert_eq!(e.lambda_clamped(), first.lambda_clamped());
    }
    let gather = |get: fn(&Engine) -> &[f64]| {
        let mut out = vec![0.0; n * m];
        for (e, _, _) in &shards {
            let r = e.agents();
            let local = get(e);
            for j in 0..m {
                out[j * n + r.start..j * n + r.end].copy_from_slice(&local[j * r.len()..(j + 1) * r.len()]);
            }
        }
        bits(&out)
    };
    Outcome {
        demand: gather(Engine::demand),
        average: gather(Engine::average),
        totals: totals.clone(),
        events: first.events().to_vec(),
        bits_lost: first.bits_lost().to_vec(),
        clamped: first.lambda_clamped().to_vec(),
        thresholds: bits(first.thresholds()),
        records: records.clone(),
    }
}

/// The whole run against the run split into each of `splits` shards.
fn check(s: &Arc<Scenario>, c: &RunConfig, what: &str, splits: &[usize]) {
    let want = whole(s, c);
    assert!(want.events.iter().any(|&e| e > 0), "{what}: the run has events");
    for &parts in splits {
        let got = split(s, c, parts);
        assert!(got == want, "{what}: {parts} shards differ from the whole run");
    }
}

/// 9,000 agents: five chunks, so five shards of one chunk each, and shards of unequal size.
fn scenario() -> Arc<Scenario> {
    Arc::new(Scenario::paper_scaled(9_000, 4).unwrap())
}

fn config(algorithm: Algorithm) -> RunConfig {
    let mut c = RunConfig::new(algorithm, STEPS);
    c.optimum = None;
    c.seed = 21;
    c.delay = 1;
    c
}

#[test]
fn every_algorithm_splits_exactly() {
    let s = scenario();
    check(&s, &config(Algorithm::Deterministic), "D-AIMD", &ALL);
    // Fewer splits for the others: a debug build is slow.
    for algorithm in [Algorithm::Stochastic, Algorithm::Classic] {
        check(&s, &config(algorithm), &format!("{algorithm}"), &[2, 5]);
    }
}

#[test]
fn churn_lossy_late_channel_and_forgetting_averages_split_exactly() {
    let s = scenario();
    let mut c = config(Algorithm::Stochastic);
    c.population = PopulationSchedule::default()
        .leave_at(10, (0..9_000).step_by(7))
        .join_at(20, [2047, 2048, 4100, 8999])
        .leave_at(25, (6000..6100).filter(|i| i % 7 != 0));
    c.channel = Channel {
        loss: Loss::GilbertElliott {
            good_to_bad: 0.05,
            bad_to_good: 0.3,
            loss_good: 0.02,
            loss_bad: 0.5,
        },
        extra_delay: ExtraDelay::Uniform { max: 3 },
    };
    c.averaging = Averaging::Window { steps: 7 };
    check(
        &s,
        &c,
        "S-AIMD, churn, Gilbert-Elliott loss, uniform extra delays, window",
        &ALL,
    );
    let mut c = config(Algorithm::Deterministic);
    c.control = ControlPolicy::integral(0.05);
    c.averaging = Averaging::Exponential { weight: 0.2 };
    c.channel = Channel {
        loss: Loss::Independent { p: 0.2 },
        extra_delay: ExtraDelay::PerAgent {
            steps: (0..9_000).map(|i| i % 4).collect(),
        },
    };
    check(
        &s,
        &c,
        "integral controller, independent loss, per-agent delays, exponential",
        &[3],
    );
}

#[test]
fn coupled_costs_split_exactly() {
    let (n, m) = (5_000, 2);
    let q: Vec<f64> = (0..n)
        .flat_map(|i| [2.0 + (i % 5) as f64, 0.5, 0.5, 1.0 + (i % 3) as f64])
        .collect();
    let lin: Vec<f64> = (0..n * m).map(|k| 0.1 * (k % 7) as f64).collect();
    let f = CoupledQuadratic::new(n, m, q, lin).unwrap();
    let resources = (0..m)
        .map(|j| Resource::new(format!("r{j}"), 40.0 * (j + 1) as f64, 0.01, 0.5, 0.1))
        .collect::<Result<Vec<_>, _>>()
        .unwrap();
    let s = Arc::new(Scenario::new(resources, Agents::new(CostModel::Quadratic(Arc::new(f)))).unwrap());
    check(&s, &config(Algorithm::Deterministic), "coupled quadratic, D-AIMD", &ALL);
}

/// The totals are the exact sums of the chunk sums, correctly rounded; not the old
/// left-to-right float sum, which depends on where the chunks start.
#[test]
fn totals_are_the_exact_sum_of_the_chunk_sums() {
    let s = scenario();
    let mut e = Engine::new(s.clone(), &config(Algorithm::Deterministic)).unwrap();
    for _ in 0..30 {
        e.step().unwrap();
    }
    let n = s.n_agents();
    for j in 0..s.n_resources() {
        let col = &e.demand()[j * n..(j + 1) * n];
        let mut exact = ExactSum::new();
        for chunk in col.chunks(aimd_core::CHUNK_AGENTS) {
            // The kernels' lane sum: eight lanes, then the remainder.
            let mut lanes = [0.0f64; 8];
            let mut it = chunk.chunks_exact(8);
            for c in &mut it {
                for k in 0..8 {
                    lanes[k] += c[k];
                }
            }
            let mut t =
                ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]));
            for &r in it.remainder() {
                t += r;
            }
            exact.add(t);
        }
        assert_eq!(e.total_demand()[j].to_bits(), exact.value().to_bits(), "resource {j}");
    }
}

#[test]
fn a_failing_shard_stops_every_shard() {
    let n = 3 * aimd_core::CHUNK_AGENTS;
    let s0 = Scenario::paper_scaled(n, 1).unwrap();
    // The last agent (in the last shard) grows past f64::MAX at step 2: x(1) = 1e308.
    let mut alpha: Vec<f64> = (0..n).flat_map(|_| s0.resources().iter().map(|r| r.alpha)).collect();
    alpha[(n - 1) * 3] = 1e308; // agent-major: agent n-1, resource 0
    let agents = s0.agents().clone().with_alpha(alpha).unwrap();
    let s = Arc::new(Scenario::new(s0.resources().to_vec(), agents).unwrap());
    let c = config(Algorithm::Deterministic);
    let errors: Vec<String> = common::in_shards(n, 3, |_, shard| {
        let mut e = Engine::new_shard(s.clone(), &c, shard).unwrap();
        (0..10)
            .find_map(|_| e.step().err())
            .map(|e| e.to_string())
            .unwrap_or_default()
    });
    let want = format!("non-finite demand (inf) at step 2, agent {}, resource 0", n - 1);
    assert!(errors[2].contains(&want), "{}", errors[2]);
    for e in &errors[..2] {
        assert!(e.contains("another shard failed at step 2"), "{e}");
    }
}

#[test]
fn bad_shards_are_refused() {
    let s = scenario();
    let c = config(Algorithm::Deterministic);
    for r in [1..100, 0..9_001, 2048..9_001] {
        let e = Engine::new_shard(
            s.clone(),
            &c,
            Shard {
                agents: r,
                group: ThreadGroup::new(1),
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("shard.agents"), "{e}");
    }
}

/// Each shard checks its own memory (a shard's state, not the whole population's), and a
/// shard that cannot start ends the run on every shard instead of leaving the others
/// waiting at the first step.
#[test]
fn a_shard_that_cannot_start_stops_every_shard() {
    use aimd_core::{MemoryLimit, Simulation};
    let s = scenario();
    let c = config(Algorithm::Deterministic);
    let n = s.n_agents();
    // A limit the whole run does not fit under, but a shard of a third of it does.
    let limit = 800 * 1024;
    assert!(MemoryLimit::bytes(limit).scope(|| Engine::new(s.clone(), &c)).is_err());
    let errors: Vec<Option<String>> = common::in_shards(n, 3, |p, shard| {
        let sim = Simulation::new(s.clone(), c.clone()).unwrap().with_shard(shard);
        // Shard 1 alone under a limit its state does not fit.
        let l = if p == 1 { 1024 } else { limit };
        MemoryLimit::bytes(l)
            .scope(|| sim.run(&mut ()))
            .err()
            .map(|e| e.to_string())
    });
    let own = errors[1].as_deref().unwrap_or_default();
    assert!(own.contains("agents") && own.contains("1.0 KiB"), "{own}");
    for e in [&errors[0], &errors[2]] {
        let e = e.as_deref().unwrap_or_default();
        assert!(e.contains("another shard could not start"), "{e}");
    }
    // Under the limit every shard fits, so the sharded run goes through.
    let ok = common::in_shards(n, 3, |_, shard| {
        MemoryLimit::bytes(limit).scope(|| Engine::new_shard(s.clone(), &c, shard).is_ok())
    });
    assert_eq!(ok, vec![true; 3]);
}

/// `optimum::solve_shard` on every shard of `parts`, each on its own thread.
fn optimum_in_shards(s: &Scenario, parts: usize) -> Vec<aimd_core::Optimum> {
    common::in_shards(s.n_agents(), parts, |_, shard| {
        aimd_core::optimum::solve_shard(s, OptimumMethod::Separable, &shard).unwrap()
    })
}

/// Separable costs with linear terms, a non-integer power and agents without the cubic
/// term: the price search's other paths (a bracket from the linear terms, real powers).
fn mixed_costs(n: usize) -> Scenario {
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..2 {
            let k = (i * 7 + j * 3) % 11;
            let t = |coef: f64, power: f64| Term {
                agent: i,
                resource: j,
                coef,
                power,
            };
            terms.push(t(0.5 + k as f64, 1.0));
            terms.push(t(1.0 + (k % 4) as f64, 2.0));
            if k % 3 != 0 {
                terms.push(t(0.25 * k as f64, 3.5));
            }
        }
    }
    let costs = SeparablePolynomial::from_terms(n, 2, &terms).unwrap();
    let r = |name: &str, c: f64| Resource::new(name, c, 0.01, 0.5, 0.1).unwrap();
    Scenario::new(
        vec![r("A", 0.8 * n as f64), r("B", 1.5 * n as f64)],
        Agents::separable(costs),
    )
    .unwrap()
}

/// The separable optimum solved distributed (every pass over each shard's own agents, the
/// exact partials, extremes and flags combined) is bit for bit the single-process one:
/// prices, objective, certificate and iterations on every shard, and the shards' parts of
/// `x*` put together are the whole `x*`. 70,000 tourist agents take the sampled first price
/// (more than 8 x 8,192 agents), which the shards gather from the sample's owners.
#[test]
fn the_distributed_separable_optimum_is_the_single_process_one() {
    let cases = [
        (Scenario::paper_scaled(70_000, 5).unwrap(), vec![2, 3]),
        (mixed_costs(9_000), vec![1, 2, 3, 7]),
    ];
    for (s, splits) in &cases {
        let whole = optimum::solve(s, OptimumMethod::Separable).unwrap();
        for &parts in splits {
            same_in_shards(s, &optimum_in_shards(s, parts), &whole, parts);
        }
    }
}

/// `optimum::solve_shard_participants` on every shard of `parts` (each with its agents' part
/// of `active`), each on its own thread.
fn participants_in_shards(s: &Scenario, active: &[bool], parts: usize) -> Vec<aimd_core::Optimum> {
    common::in_shards(s.n_agents(), parts, |_, shard| {
        let mask = &active[shard.agents.clone()];
        optimum::solve_shard_participants(s, OptimumMethod::Separable, &shard, mask).unwrap()
    })
}

/// The optima `got` of the shards of `parts` are `whole`, bit for bit (prices, objective,
/// certificate, iterations, status, fingerprint), each holding its own part of `x*`.
fn same_in_shards(s: &Scenario, got: &[aimd_core::Optimum], whole: &aimd_core::Optimum, parts: usize) {
    let (n, m) = (s.n_agents(), s.n_resources());
    let what = format!("{n} agents in {parts} shards");
    for o in got {
        assert_eq!(bits(&o.prices), bits(&whole.prices), "{what}: prices");
        assert_eq!(o.objective.to_bits(), whole.objective.to_bits(), "{what}: objective");
        assert_eq!(
            format!("{:?}", o.kkt),
            format!("{:?}", whole.kkt),
            "{what}: certificate"
        );
        assert_eq!(
            (o.iterations, o.status, o.fingerprint),
            (whole.iterations, whole.status, whole.fingerprint),
            "{what}"
        );
    }
    let ranges = shard_ranges(n, parts);
    let mut x = Vec::with_capacity(n * m);
    for j in 0..m {
        for (o, r) in got.iter().zip(&ranges) {
            assert_eq!(o.x.len(), r.len() * m, "{what}: a shard holds its own part of x*");
            x.extend_from_slice(&o.x[j * r.len()..(j + 1) * r.len()]);
        }
    }
    assert_eq!(bits(&x), bits(&whole.x), "{what}: x*");
}

/// The largest `|a - b| / scale` over the entries.
fn max_rel(a: &[f64], b: &[f64], scale: f64) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f64::max)
}

/// The optimum of the participants (an optimum re-solved as agents come and go): the price
/// search over all agents with the absent ones masked (chunks of the global numbering)
/// agrees to 1e-9 with solving the participants' own scenario (re-numbered from 0, the
/// method before the masked search), is certified on its own and by the certificate of
/// the participants' scenario, and solved distributed it is bit for bit the same on 1, 2, 3
/// and 7 shards, each shard holding its own part of `x*`. 90,000 tourist agents of whom
/// about 68,800 participate take the sampled first price (drawn over the participants in
/// global order, with a whole chunk absent); the mixed costs take the linear terms' bracket.
#[test]
fn the_optimum_of_the_participants_is_the_subset_optimum_and_solved_distributed() {
    let absent_90k = |i: usize| i % 5 == 2 || (10_000..14_000).contains(&i);
    let cases: [(Scenario, Vec<bool>, Vec<usize>); 2] = [
        (
            Scenario::paper_scaled(90_000, 5).unwrap(),
            (0..90_000).map(|i| !absent_90k(i)).collect(),
            vec![2, 3],
        ),
        (
            mixed_costs(9_000),
            (0..9_000).map(|i| i % 3 != 0).collect(),
            vec![1, 2, 3, 7],
        ),
    ];
    for (s, active, splits) in &cases {
        let (n, m) = (s.n_agents(), s.n_resources());
        let who: Vec<usize> = (0..n).filter(|&i| active[i]).collect();
        let k = who.len();
        let masked = optimum::solve_participants(s, OptimumMethod::Separable, active).unwrap();
        let sub_s = s.subset(&who).unwrap();
        let sub = optimum::solve(&sub_s, OptimumMethod::Separable).unwrap();
        let what = format!("{k} of {n} agents");
        // Against the re-numbered solve, to rounding.
        for (j, (&a, &b)) in masked.prices.iter().zip(&sub.prices).enumerate() {
            assert!((a / b - 1.0).abs() <= 1e-9, "{what}: price {j}: {a} vs {b}");
        }
        println!(
            "{what}: prices {:?} vs the re-numbered {:?}, objective {} vs {}",
            masked.prices, sub.prices, masked.objective, sub.objective
        );
        assert!(
            (masked.objective / sub.objective - 1.0).abs() <= 1e-9,
            "{what}: objective"
        );
        let mut restricted = Vec::with_capacity(k * m);
        for j in 0..m {
            let share = s.capacities()[j] / k as f64;
            let col: Vec<f64> = who.iter().map(|&i| masked.x[j * n + i]).collect();
            let d = max_rel(&col, &sub.x[j * k..(j + 1) * k], share);
            assert!(d <= 1e-9, "{what}: resource {j}: x* differs by {d:e} of the share");
            assert!((0..n).filter(|&i| !active[i]).all(|i| masked.x[j * n + i] == 0.0));
            restricted.extend(col);
        }
        assert!(masked.kkt.holds(1e-9), "{what}: {:?}", masked.kkt);
        assert_eq!(
            masked.kkt.active, sub.kkt.active,
            "{what}: active entries of the participants"
        );
        // The participants' scenario certifies the masked answer too.
        let as_sub = aimd_core::Optimum {
            x: restricted,
            ..masked.clone()
        };
        assert!(optimum::kkt_report(&sub_s, &as_sub).unwrap().holds(1e-9), "{what}");
        // Not the optimum of every agent, and the fingerprint says so.
        assert!(!masked.belongs_to(s));
        for &parts in splits {
            same_in_shards(s, &participants_in_shards(s, active, parts), &masked, parts);
        }
    }
    // Everyone participating is the optimum of every agent, bit for bit.
    let s = mixed_costs(5_000);
    let all = optimum::solve_participants(&s, OptimumMethod::Auto, &[true; 5_000]).unwrap();
    let whole = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    assert_eq!((bits(&all.x), bits(&all.prices)), (bits(&whole.x), bits(&whole.prices)));
    assert!(all.belongs_to(&s));
}

/// A mask of the wrong length and a mask of nobody are errors naming the field.
#[test]
fn a_bad_participation_mask_is_refused() {
    let s = Scenario::paper(1).unwrap();
    let short = optimum::solve_participants(&s, OptimumMethod::Auto, &[true; 59]).unwrap_err();
    assert!(short.to_string().contains("active"), "{short}");
    assert!(short.to_string().contains("59"), "{short}");
    let nobody = optimum::solve_participants(&s, OptimumMethod::Auto, &[false; 60]).unwrap_err();
    assert!(nobody.to_string().contains("no agent participating"), "{nobody}");
}
