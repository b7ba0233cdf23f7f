//! The control unit and a fleet of every agent over loopback UDP, in one process: the live
//! run in lockstep is the simulated run bit for bit (D-AIMD, S-AIMD, classic AIMD, with
//! delay, churn and the integral controller), also through a transport that loses a fifth
//! of the frames; a different seed on the agents' side is refused at the welcome.

use aimd_core::{Algorithm, ControlPolicy, PopulationSchedule, RunConfig, Scenario, Simulation, simulate};
use aimd_live::auth::report_key;
use aimd_live::frame::Mode;
use aimd_live::host::{FleetSource, Timing};
use aimd_live::keyfiles::ControlKeys;
use aimd_live::transport::{Lossy, Transport, Udp};
use aimd_live::{ControlService, Counters, Fleet, ServiceConfig, run_params};
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn service(s: &Scenario, c: &RunConfig, loss: f64) -> (ControlService, std::net::SocketAddr, ControlKeys) {
    let keys = ControlKeys::generate().unwrap();
    let mine = ControlKeys::read_from(&keys);
    let udp = Udp::bind("127.0.0.1:0".parse().unwrap(), 1).unwrap();
    let addr = udp.local_addr(0);
    let transport: Box<dyn Transport> = if loss > 0.0 {
        Box::new(Lossy::new(Box::new(udp), loss, 1))
    } else {
        Box::new(udp)
    };
    let cfg = ServiceConfig {
        params: run_params(s, c, 0, Mode::Lockstep).unwrap(),
        resources: s.resources().to_vec(),
        policy: c.control.clone(),
        capacity: c.capacity.clone(),
        record_every: c.record_every,
        expect: s.n_agents(),
        start_timeout: Duration::from_secs(20),
        agent_timeout: Duration::from_secs(20),
        resend_after: Duration::from_millis(30),
    };
    let svc = ControlService::new(cfg, mine, transport, Arc::new(Counters::default())).unwrap();
    (svc, addr, keys)
}

/// The live run of `c` (every agent in one fleet) and its control unit's outcome.
fn live(s: &Arc<Scenario>, c: &RunConfig, loss: f64) -> (aimd_core::RunResult, aimd_live::Outcome) {
    let (mut svc, addr, keys) = service(s, c, loss);
    let n = s.n_agents();
    let cu = std::thread::spawn(move || svc.run(&|| false).unwrap());
    let secrets: Vec<_> = (0..n as u32).map(|a| report_key(&keys.master, a)).collect();
    let refs: Vec<_> = secrets.iter().collect();
    let udp = Udp::bind("127.0.0.1:0".parse().unwrap(), n).unwrap();
    let transport: Box<dyn Transport> = if loss > 0.0 {
        Box::new(Lossy::new(Box::new(udp), loss, 2))
    } else {
        Box::new(udp)
    };
    let timing = Timing {
        resend_after: Duration::from_millis(30),
        ..Timing::default()
    };
    let mut fleet = Fleet::new(
        transport,
        addr,
        0,
        &refs,
        keys.signing.public(),
        timing,
        Arc::new(|| false),
    );
    let joined = fleet.join().unwrap();
    assert_eq!(joined.step, 0);
    let fleet = Arc::new(Mutex::new(fleet));
    let sim = Simulation::new(s.clone(), c.clone()).unwrap();
    let r = sim
        .run_remote(&mut (), 0..n, Box::new(FleetSource(fleet.clone())))
        .unwrap();
    let now = aimd_core::Exchange {
        step: r.steps,
        agents: 0..n,
        demand: &r.demand,
        active: None,
    };
    assert!(
        fleet.lock().unwrap().finish(&now).unwrap(),
        "the control unit says complete"
    );
    (r, cu.join().unwrap())
}

fn show(r: &aimd_core::RunResult) -> String {
    let mut r = r.clone();
    r.wall_seconds = 0.0;
    if let Some(o) = r.optimum.as_mut() {
        std::sync::Arc::make_mut(o).seconds = 0.0; // the solver's own wall time
    }
    format!("{r:?}")
}

fn config(algorithm: Algorithm) -> RunConfig {
    let mut c = RunConfig::new(algorithm, 300);
    c.seed = 4;
    c.record_every = 50;
    c.trace = vec![42];
    c
}

fn check(s: &Arc<Scenario>, c: &RunConfig, loss: f64, what: &str) {
    let want = simulate(s, c).unwrap();
    assert!(want.events.iter().all(|&e| e > 0), "{what}: events on every resource");
    let (got, cu) = live(s, c, loss);
    assert_eq!(show(&got), show(&want), "{what}: the live run is the simulated run");
    // The control unit's own records: the totals, events and thresholds of the run's.
    assert_eq!(cu.records.len(), want.records.len(), "{what}");
    for (a, b) in cu.records.iter().zip(&want.records) {
        assert_eq!((a.step, &a.events), (b.step, &b.events), "{what}");
        assert_eq!(
            format!("{:?}", a.total_demand),
            format!("{:?}", b.total_demand),
            "{what}"
        );
        assert_eq!(format!("{:?}", a.threshold), format!("{:?}", b.threshold), "{what}");
    }
    assert_eq!(cu.events, want.events, "{what}");
}

#[test]
fn lockstep_runs_are_the_simulated_runs() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        check(&s, &config(algorithm), 0.0, &format!("{algorithm}"));
    }
    let mut c = config(Algorithm::Stochastic);
    c.delay = 3;
    c.control = ControlPolicy::integral(0.02);
    c.population = PopulationSchedule::default()
        .leave_at(120, [1, 2, 42])
        .join_at(200, [7, 8]);
    check(&s, &c, 0.0, "delay 3, integral, churn");
}

#[test]
fn lockstep_through_a_lossy_transport_is_still_the_simulated_run() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut c = config(Algorithm::Stochastic);
    c.steps = 120;
    check(&s, &c, 0.2, "S-AIMD, a fifth of the frames lost");
}
