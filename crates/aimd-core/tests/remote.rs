//! Engines whose bits come from a control unit elsewhere (`Engine::new_remote`): a control
//! unit that adds the agents' reported demands with `total_demand` and sends its bits gives,
//! bit for bit, the simulated run, whether one remote engine holds every agent or several
//! hold ranges of them that do not start on chunk boundaries. A source that ends the run
//! leaves the state of that step, marked incomplete.

use aimd_core::{
    Algorithm, Averaging, BitSource, Channel, ControlPolicy, ControlUnit, Engine, Exchange, Loss, PopulationSchedule,
    RunConfig, Scenario, Simulation, simulate, total_demand,
};
use std::ops::ControlFlow;
use std::sync::{Arc, Condvar, Mutex};

/// The control unit of a run, fed the demands of every agent by one or more engines.
struct Hub {
    state: Mutex<HubState>,
    turn: Condvar,
}

struct HubState {
    unit: ControlUnit,
    n: usize,
    m: usize,
    parts: usize,
    /// `x(k)` of every agent, column-major, as reported for the step being decided.
    column: Vec<f64>,
    reported: usize,
    step: u64,
    bits: Vec<bool>,
    /// The steps decided so far (a part waits until its step is decided).
    decided: u64,
    stop_at: Option<u64>,
}

impl Hub {
    fn new(s: &Scenario, c: &RunConfig, parts: usize, stop_at: Option<u64>) -> Arc<Self> {
        let (n, m) = (s.n_agents(), s.n_resources());
        Arc::new(Self {
            state: Mutex::new(HubState {
                unit: ControlUnit::with_policy(s.resources(), &c.control),
                n,
                m,
                parts,
                column: vec![0.0; n * m],
                reported: 0,
                step: 0,
                bits: vec![false; m],
                decided: 0,
                stop_at,
            }),
            turn: Condvar::new(),
        })
    }
}

struct Part(Arc<Hub>);

impl BitSource for Part {
    fn bits(&mut self, now: &Exchange<'_>, bits: &mut [bool]) -> aimd_core::Result<ControlFlow<()>> {
        let mut st = self.0.state.lock().unwrap();
        assert_eq!(st.step, now.step, "every part reports the step being decided");
        let (n, m, r) = (st.n, st.m, now.agents.clone());
        for j in 0..m {
            let local = &now.demand[j * r.len()..(j + 1) * r.len()];
            for (i, &x) in local.iter().enumerate() {
                let live = now.active.is_none_or(|a| a[i]);
                st.column[j * n + r.start + i] = if live { x } else { 0.0 };
            }
        }
        st.reported += 1;
        if st.reported == st.parts {
            if st.stop_at == Some(now.step) {
                st.decided = u64::MAX;
            } else {
                let totals: Vec<f64> = st.column.chunks(n).map(total_demand).collect();
                st.bits = st.unit.observe(&totals).to_vec();
                st.decided = now.step + 1;
            }
            st.reported = 0;
            self.0.turn.notify_all();
        }
        let st = self.0.turn.wait_while(st, |s| s.decided <= now.step).unwrap();
        if st.decided == u64::MAX {
            return Ok(ControlFlow::Break(()));
        }
        bits.copy_from_slice(&st.bits);
        drop(st);
        let mut st = self.0.state.lock().unwrap();
        // The last part to read the bits moves the hub to the next step.
        st.reported += 1;
        if st.reported == st.parts {
            st.reported = 0;
            st.step += 1;
            self.0.turn.notify_all();
        } else {
            let next = now.step + 1;
            drop(self.0.turn.wait_while(st, |s| s.step < next).unwrap());
        }
        Ok(ControlFlow::Continue(()))
    }
}

fn scenario() -> Arc<Scenario> {
    // Three chunks of agents: the totals add chunk sums exactly.
    Arc::new(Scenario::paper_scaled(4_500, 2).unwrap())
}

fn config(algorithm: Algorithm) -> RunConfig {
    let mut c = RunConfig::new(algorithm, 30);
    c.seed = 9;
    c.record_every = 10;
    c.optimum = None;
    c.trace = vec![3, 2049];
    c
}

/// The result's numbers and records, through their bits.
fn show(r: &aimd_core::RunResult) -> String {
    let mut r = r.clone();
    r.wall_seconds = 0.0;
    format!("{r:?}")
}

/// The run through remote engines over `ranges` (each on its own thread).
fn remote(s: &Arc<Scenario>, c: &RunConfig, ranges: &[std::ops::Range<usize>]) -> Vec<aimd_core::RunResult> {
    let hub = Hub::new(s, c, ranges.len(), None);
    std::thread::scope(|scope| {
        let handles: Vec<_> = ranges
            .iter()
            .map(|r| {
                let (hub, sim) = (hub.clone(), Simulation::new(s.clone(), c.clone()).unwrap());
                scope.spawn(move || sim.run_remote(&mut (), r.clone(), Box::new(Part(hub))).unwrap())
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

#[test]
fn one_remote_engine_of_every_agent_is_the_simulated_run() {
    let s = scenario();
    let mut cases = Vec::new();
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        cases.push((format!("{algorithm}"), config(algorithm)));
    }
    let mut c = config(Algorithm::Stochastic);
    c.steps = 150;
    c.delay = 3;
    c.control = ControlPolicy::integral(0.05);
    c.population = PopulationSchedule::default()
        .leave_at(5, (0..4_500).step_by(5))
        .join_at(12, [11, 2046, 4096]);
    c.channel = Channel {
        loss: Loss::Independent { p: 0.1 },
        ..Channel::default()
    };
    c.averaging = Averaging::Exponential { weight: 0.1 };
    cases.push(("delay 3, integral, churn, loss, exponential".into(), c));
    for (what, c) in cases {
        let want = simulate(&s, &c).unwrap();
        assert!(want.events.iter().any(|&e| e > 0), "{what}: the run has events");
        let all = 0..s.n_agents();
        let got = remote(&s, &c, std::slice::from_ref(&all));
        assert_eq!(show(&got[0]), show(&want), "{what}");
    }
}

#[test]
fn remote_engines_over_any_ranges_move_their_agents_as_the_whole_run() {
    let s = scenario();
    let mut c = config(Algorithm::Stochastic);
    c.delay = 2;
    c.trace = Vec::new();
    let want = simulate(&s, &c).unwrap();
    let ranges = [0..7, 7..2050, 2050..4_500];
    let got = remote(&s, &c, &ranges);
    let m = s.n_resources();
    let n = s.n_agents();
    for (r, part) in ranges.iter().zip(&got) {
        for j in 0..m {
            let local = &part.demand[j * r.len()..(j + 1) * r.len()];
            let whole = &want.demand[j * n + r.start..j * n + r.end];
            let same = local.iter().zip(whole).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "agents {r:?}, resource {j}: demands differ from the whole run");
        }
    }
    // A different seed is a different run: the comparison can fail.
    let mut other = c.clone();
    other.seed += 1;
    let got = remote(&s, &other, &ranges);
    assert_ne!(
        got[2].demand.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        want.demand[2 * n + 2050..]
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    );
}

#[test]
fn a_source_that_ends_the_run_leaves_that_step_incomplete() {
    let s = scenario();
    let c = config(Algorithm::Deterministic);
    let hub = Hub::new(&s, &c, 1, Some(17));
    let sim = Simulation::new(s.clone(), c.clone()).unwrap();
    let got = sim.run_remote(&mut (), 0..s.n_agents(), Box::new(Part(hub))).unwrap();
    assert!(!got.complete);
    assert_eq!(got.steps, 17);
    let mut short = c.clone();
    short.steps = 17;
    let want = simulate(&s, &short).unwrap();
    assert_eq!(got.demand, want.demand);
    assert_eq!(got.events, want.events);
    assert_eq!(got.records.last().map(|r| r.step), Some(17));
    assert_eq!(got.traces[0].demand, want.traces[0].demand);
}

#[test]
fn bad_ranges_are_refused() {
    let s = scenario();
    let c = config(Algorithm::Deterministic);
    for r in [0..0, 10..4_501, 4_500..4_500] {
        let hub = Hub::new(&s, &c, 1, None);
        let e = Engine::new_remote(s.clone(), &c, r.clone(), Box::new(Part(hub))).unwrap_err();
        assert!(
            e.to_string().contains("is not a non-empty range of the 4500 agents"),
            "{r:?}: {e}"
        );
    }
}
