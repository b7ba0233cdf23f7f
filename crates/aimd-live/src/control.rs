//! The control unit as a service: the engine's own [`ControlUnit`] deciding each step's
//! bits from the total demand its [`Meter`] senses (by default the agents' reports, added
//! exactly as the engine adds them, [`aimd_core::total_demand`]) against the capacities of
//! the run's schedule (or those a [`CapacityMeter`] senses); welcomes, signed bits and
//! ends out; hellos, reports and goodbyes in; every bad frame dropped and counted
//! (docs/protocol.md, "Control unit").
//!
//! It reads no agent's cost: only the resources' public parameters and the run's settings.

use crate::auth::{Tagger, report_key};
use crate::counters::{Counters, Reject};
use crate::frame::{Frame, Kind, Mode, RunParams, Writer};
use crate::keyfiles::ControlKeys;
use crate::meter::{CapacityMeter, Meter, MeterError, Reports};
use crate::transport::{Batch, Peer, Transport};
use aimd_core::{CapacitySchedule, ControlPolicy, ControlUnit, Resource};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long a control unit answers reports with the end of the run after it, at most.
pub const LINGER: Duration = Duration::from_secs(3);

/// How a control unit runs one run.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// What the welcome tells the agents (and the pacing).
    pub params: RunParams,
    /// The resources (capacities and thresholds the control unit compares with).
    pub resources: Vec<Resource>,
    /// Fixed thresholds or the integral controller.
    pub policy: ControlPolicy,
    /// The run's capacities `C_j(k)` (the engine's `RunConfig::capacity`): the observation
    /// of `x(k)` compares with `gamma_j * C_j(k)`, as in the simulated run. A capacity
    /// meter ([`ControlService::with_capacity_meter`]) takes precedence over it.
    pub capacity: Arc<CapacitySchedule>,
    /// Record the totals every this many steps (and at the last step).
    pub record_every: u64,
    /// Agents that must have joined before step 0.
    pub expect: usize,
    /// How long to wait for them.
    pub start_timeout: Duration,
    /// An agent not heard from for this long counts as leaving.
    pub agent_timeout: Duration,
    /// Lockstep: bits sent again to an agent whose report is this late.
    pub resend_after: Duration,
}

/// The control unit's record of one step: what it observed and had sent.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Step `k`.
    pub step: u64,
    /// `S_j(k)`: the total demand observed.
    pub total_demand: Vec<f64>,
    /// One-bits sent before this step, per resource.
    pub events: Vec<u64>,
    /// `gamma_j(k)`.
    pub threshold: Vec<f64>,
    /// `C_j(k)`, the capacities the observation of `x(k)` compares with; empty when they
    /// are the resources' own throughout (a constant schedule and no capacity meter).
    pub capacity: Vec<f64>,
    /// Agents in the run at this step.
    pub agents_alive: u64,
    /// Reports late so far.
    pub reports_late: u64,
    /// Reports missing so far.
    pub reports_missing: u64,
    /// Frames rejected so far (every reason).
    pub frames_rejected: u64,
}

/// How a run of the service ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Its session id.
    pub session: u64,
    /// Steps carried out.
    pub steps: u64,
    /// Whether every step was (else it was stopped).
    pub complete: bool,
    /// The records.
    pub records: Vec<Record>,
    /// One-bits sent per resource.
    pub events: Vec<u64>,
    /// The thresholds at the end.
    pub thresholds: Vec<f64>,
    /// Wall time of the steps.
    pub wall_seconds: f64,
}

/// Why the service could not carry out a run.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The sockets failed.
    #[error("network: {0}")]
    Transport(#[from] std::io::Error),
    /// The meter gave no totals.
    #[error("{0}")]
    Meter(#[from] MeterError),
    /// Too few agents joined before the start timeout.
    #[error("only {joined} of the {expected} agents joined within {seconds} s (--start-timeout)")]
    TooFewAgents {
        /// Agents that joined.
        joined: usize,
        /// Agents expected.
        expected: usize,
        /// The timeout.
        seconds: f64,
    },
}

/// One agent as the control unit knows it.
#[derive(Debug, Default)]
struct Slot {
    tagger: Option<Tagger>,
    /// Where it is: `Some` while it is in the run.
    peer: Option<Peer>,
    last_nonce: u64,
    /// The step it joined at (what a repeated hello's welcome says again).
    joined_at: u64,
    last_heard: Option<Instant>,
    /// `k + 1` once its report of step `k` is in (lockstep), or the step of the last report
    /// held (periodic).
    reported: u64,
}

/// The control unit of one run at a time.
pub struct ControlService {
    cfg: ServiceConfig,
    keys: ControlKeys,
    transport: Box<dyn Transport>,
    counters: Arc<Counters>,
    session: u64,
    step: u64,
    n: usize,
    m: usize,
    slots: Vec<Slot>,
    /// The demands of the step being decided, column-major `n x m` (0 for absent agents).
    column: Vec<f64>,
    meter: Box<dyn Meter>,
    /// `S_j(k)` as the meter sensed it, for the step being decided.
    totals: Vec<f64>,
    /// Senses `C_j(k)` in place of the schedule, when given.
    capacity_meter: Option<Box<dyn CapacityMeter>>,
    /// `C_j(k)` of the step being decided (kept only when the capacities move).
    capacity: Vec<f64>,
    /// The resources' own `C_j` (what a schedule holds before its first change).
    base_capacity: Vec<f64>,
    unit: ControlUnit,
    writer: Writer,
    out: Batch,
    inbox: Batch,
    /// The last bits frame, signed, for resends.
    bits_frame: Vec<u8>,
    /// Agents in the run whose report of this step is not in (lockstep).
    pending: usize,
    alive: usize,
}

impl std::fmt::Debug for ControlService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControlService")
            .field("session", &self.session)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl ControlService {
    /// A service for one run over `transport` (one endpoint), with a fresh random session.
    pub fn new(
        cfg: ServiceConfig,
        keys: ControlKeys,
        transport: Box<dyn Transport>,
        counters: Arc<Counters>,
    ) -> std::io::Result<Self> {
        let (n, m) = (cfg.params.n_agents as usize, cfg.resources.len());
        let session = loop {
            let s = u64::from_be_bytes(
                crate::auth::Secret::random()?.expose()[..8]
                    .try_into()
                    .expect("8 bytes"),
            );
            if s != 0 {
                break s;
            }
        };
        Ok(Self {
            unit: ControlUnit::with_policy(&cfg.resources, &cfg.policy).with_capacity(cfg.capacity.clone()),
            keys,
            transport,
            counters,
            session,
            step: 0,
            n,
            m,
            slots: (0..n).map(|_| Slot::default()).collect(),
            column: vec![0.0; n * m],
            meter: Box::new(Reports),
            totals: vec![0.0; m],
            capacity_meter: None,
            capacity: cfg.resources.iter().map(|r| r.capacity).collect(),
            base_capacity: cfg.resources.iter().map(|r| r.capacity).collect(),
            writer: Writer::new(),
            out: Batch::new(),
            inbox: Batch::new(),
            bits_frame: Vec::new(),
            pending: 0,
            alive: 0,
            cfg,
        })
    }

    /// Senses the totals with `meter` instead of adding the agents' reports (the reports
    /// still say that an agent has its bits, in lockstep).
    pub fn with_meter(mut self, meter: Box<dyn Meter>) -> Self {
        self.meter = meter;
        self
    }

    /// Senses the capacities of each step with `meter` instead of reading the schedule:
    /// before the observation of `x(k)` the meter is asked for `C_j(k)` and the control
    /// unit compares with those ([`ControlUnit::set_capacity`]).
    pub fn with_capacity_meter(mut self, meter: Box<dyn CapacityMeter>) -> Self {
        self.capacity_meter = Some(meter);
        self
    }

    /// Whether the capacities may move: a schedule that does, or a capacity meter (the
    /// records then carry them).
    fn capacities_move(&self) -> bool {
        self.capacity_meter.is_some() || !self.cfg.capacity.is_constant()
    }

    /// `C_j(k)` of step `k` into `self.capacity`: the capacity meter's, set on the control
    /// unit, or the schedule's (which the unit reads itself).
    fn sense_capacity(&mut self, k: u64) -> Result<(), ServiceError> {
        if let Some(meter) = self.capacity_meter.as_mut() {
            meter.capacities(k, &mut self.capacity)?;
            if !self.unit.set_capacity(&self.capacity) {
                return Err(ServiceError::Meter(MeterError(format!(
                    "the capacity meter {}, asked for step {k}: {:?} are not {} finite capacities > 0",
                    meter.describe(),
                    self.capacity,
                    self.m
                ))));
            }
        } else if !self.cfg.capacity.is_constant() {
            self.cfg.capacity.fill(&self.base_capacity, k, &mut self.capacity);
        }
        Ok(())
    }

    /// The session id of this run.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// Carries out the run: waits for the agents, then decides every step, until the last
    /// or until `stop()` says to stop (the outcome is then incomplete).
    pub fn run(&mut self, stop: &dyn Fn() -> bool) -> Result<Outcome, ServiceError> {
        self.wait_for_agents(stop)?;
        let started = Instant::now();
        let mut records = Vec::new();
        let steps = self.cfg.params.steps;
        let complete = loop {
            let closed = match self.cfg.params.mode {
                Mode::Lockstep => self.collect_lockstep(stop)?,
                Mode::Periodic { period_us } => {
                    self.collect_periodic(started + Duration::from_micros(period_us) * self.step as u32, stop)?
                }
            };
            let k = self.step;
            self.meter.totals(k, &self.column, self.n, &mut self.totals)?;
            let due = (k > 0 && k.is_multiple_of(self.cfg.record_every)) || k == steps || (!closed && k > 0);
            if self.capacity_meter.is_some() || due {
                self.sense_capacity(k)?;
            }
            if due {
                records.push(self.record());
            }
            if !closed || k == steps {
                self.end(closed)?;
                break closed;
            }
            self.decide()?;
        };
        Ok(Outcome {
            session: self.session,
            steps: self.step,
            complete,
            records,
            events: self.unit.bits_sent().to_vec(),
            thresholds: self.unit.thresholds().to_vec(),
            wall_seconds: started.elapsed().as_secs_f64(),
        })
    }

    fn record(&self) -> Record {
        Record {
            step: self.step,
            total_demand: self.totals.clone(),
            events: self.unit.bits_sent().to_vec(),
            threshold: self.unit.thresholds().to_vec(),
            capacity: if self.capacities_move() {
                self.capacity.clone()
            } else {
                Vec::new()
            },
            agents_alive: self.alive as u64,
            reports_late: Counters::get(&self.counters.reports_late),
            reports_missing: Counters::get(&self.counters.reports_missing),
            frames_rejected: self.counters.rejections().iter().map(|(_, c)| c).sum(),
        }
    }

    /// Observes the totals of this step, signs and broadcasts its bits, moves to the next.
    fn decide(&mut self) -> std::io::Result<()> {
        let bits = self.unit.observe(&self.totals).to_vec();
        self.writer.bits(self.session, self.step, &bits);
        self.keys.signing.append(self.writer.buffer());
        self.bits_frame.clear();
        self.bits_frame.extend_from_slice(self.writer.as_slice());
        self.out.clear();
        let frame = std::mem::take(&mut self.bits_frame);
        self.push_to_everyone(&frame);
        self.bits_frame = frame;
        self.step += 1;
        Counters::bump(&self.counters.step);
        self.pending = self.alive;
        self.send_out()
    }

    /// Adds `frame` for every agent in the run to the batch: once to [`Peer::Everyone`] over
    /// a transport that broadcasts, else a copy to each.
    fn push_to_everyone(&mut self, frame: &[u8]) {
        if self.transport.broadcasts() {
            if self.alive > 0 {
                self.out.push(0, Peer::Everyone, frame);
            }
            return;
        }
        let mut at = None;
        for s in &self.slots {
            if let Some(p) = s.peer {
                match &at {
                    None => at = Some(self.out.push(0, p, frame)),
                    Some(r) => self.out.push_again(0, p, r.clone()),
                }
            }
        }
    }

    fn send_out(&mut self) -> std::io::Result<()> {
        let items = self.out.items();
        self.counters
            .frames_out
            .fetch_add(items.len() as u64, std::sync::atomic::Ordering::Relaxed);
        let bytes: usize = items.iter().map(|i| i.bytes.len()).sum();
        self.counters
            .bytes_out
            .fetch_add(bytes as u64, std::sync::atomic::Ordering::Relaxed);
        self.transport.send(&self.out)
    }

    /// Sends the end of the run, then answers reports with it again until every agent in
    /// the run has said goodbye (it does once it has the end) or [`LINGER`] passed.
    fn end(&mut self, complete: bool) -> std::io::Result<()> {
        self.writer.end(self.session, self.step, self.m, complete);
        self.keys.signing.append(self.writer.buffer());
        let frame = self.writer.as_slice().to_vec();
        self.out.clear();
        let mut waiting: Vec<bool> = self.slots.iter().map(|s| s.peer.is_some()).collect();
        self.push_to_everyone(&frame);
        self.send_out()?;
        let until = Instant::now() + LINGER;
        while Instant::now() < until && waiting.contains(&true) {
            self.inbox.clear();
            self.transport.recv(&mut self.inbox, until)?;
            let inbox = std::mem::take(&mut self.inbox);
            self.out.clear();
            for item in inbox.items() {
                if let Some((a, kind)) = self.authentic(inbox.bytes(item)) {
                    match kind {
                        Kind::Goodbye => waiting[a] = false,
                        _ => {
                            self.out.push(0, item.peer, &frame);
                        }
                    }
                }
            }
            self.inbox = inbox;
            self.send_out()?;
        }
        Ok(())
    }

    /// The agent and kind of an authentic report or goodbye of this session.
    fn authentic(&mut self, bytes: &[u8]) -> Option<(usize, Kind)> {
        let f = Frame::decode(bytes).ok()?;
        let h = f.header;
        let a = h.agent as usize;
        if h.session != self.session || !matches!(h.kind, Kind::Report | Kind::Goodbye) || a >= self.n {
            return None;
        }
        let master = &self.keys.master;
        let tagger = self.slots[a]
            .tagger
            .get_or_insert_with(|| Tagger::new(&report_key(master, h.agent)));
        tagger.check(f.signed_part, f.trailer).then_some((a, h.kind))
    }

    /// Waits until `expect` agents have joined (their welcome is for step 0).
    fn wait_for_agents(&mut self, stop: &dyn Fn() -> bool) -> Result<(), ServiceError> {
        let deadline = Instant::now() + self.cfg.start_timeout;
        while self.alive < self.cfg.expect {
            if stop() {
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(ServiceError::TooFewAgents {
                    joined: self.alive,
                    expected: self.cfg.expect,
                    seconds: self.cfg.start_timeout.as_secs_f64(),
                });
            }
            self.receive(deadline.min(Instant::now() + Duration::from_millis(100)))?;
        }
        Ok(())
    }

    /// Lockstep: waits until every agent in the run has reported this step (or left);
    /// `false` when told to stop first.
    fn collect_lockstep(&mut self, stop: &dyn Fn() -> bool) -> Result<bool, ServiceError> {
        let mut resend = Instant::now() + self.cfg.resend_after;
        while self.pending > 0 {
            if stop() {
                return Ok(false);
            }
            self.receive(resend)?;
            let now = Instant::now();
            if now >= resend && self.pending > 0 {
                self.time_out_or_resend(now)?;
                resend = now + self.cfg.resend_after;
            }
        }
        Ok(!stop())
    }

    /// Periodic: takes the reports that arrive until this step's tick (`tick`).
    fn collect_periodic(&mut self, tick: Instant, stop: &dyn Fn() -> bool) -> Result<bool, ServiceError> {
        while Instant::now() < tick {
            if stop() {
                return Ok(false);
            }
            self.receive(tick)?;
        }
        let now = Instant::now();
        let k = self.step;
        for a in 0..self.n {
            let s = &self.slots[a];
            if s.peer.is_none() {
                continue;
            }
            if self.silent_too_long(s, now) {
                self.leave(a, true);
            } else if s.reported != k && k > 0 {
                Counters::bump(&self.counters.reports_missing); // its last report held
            }
        }
        Ok(!stop())
    }

    /// Whether an agent has been silent for longer than the agent timeout, counting from
    /// no earlier than the transport's link came up (a broker's outage is not the agent's).
    fn silent_too_long(&self, s: &Slot, now: Instant) -> bool {
        let up = self.transport.link_up_since();
        s.last_heard
            .is_some_and(|t| now.duration_since(up.map_or(t, |u| u.max(t))) > self.cfg.agent_timeout)
    }

    /// Agents whose report of this step is missing: out of the run past the agent
    /// timeout, else their bits sent again.
    fn time_out_or_resend(&mut self, now: Instant) -> std::io::Result<()> {
        let k = self.step;
        self.out.clear();
        let mut at = None;
        for a in 0..self.n {
            let s = &self.slots[a];
            let Some(peer) = s.peer else { continue };
            if s.reported == k + 1 {
                continue;
            }
            if self.silent_too_long(s, now) {
                Counters::bump(&self.counters.reports_missing);
                self.leave(a, true);
            } else if k > 0 {
                match &at {
                    None => at = Some(self.out.push(0, peer, &self.bits_frame)),
                    Some(r) => self.out.push_again(0, peer, r.clone()),
                }
                Counters::bump(&self.counters.resends);
            }
        }
        self.send_out()
    }

    /// Takes agent `a` out of the run: its demand released (0 from this step on).
    fn leave(&mut self, a: usize, timed_out: bool) {
        let s = &mut self.slots[a];
        if s.peer.take().is_none() {
            return;
        }
        if self.cfg.params.mode == Mode::Lockstep && s.reported != self.step + 1 {
            self.pending -= 1;
        }
        for j in 0..self.m {
            self.column[j * self.n + a] = 0.0;
        }
        self.alive -= 1;
        Counters::bump(&self.counters.leaves);
        if timed_out {
            Counters::bump(&self.counters.timeouts);
        }
        self.counters
            .agents_alive
            .store(self.alive as u64, std::sync::atomic::Ordering::Relaxed);
    }

    /// Receives and handles frames until at least one came or `deadline` passed.
    fn receive(&mut self, deadline: Instant) -> std::io::Result<()> {
        let mut inbox = std::mem::take(&mut self.inbox);
        inbox.clear();
        self.transport.recv(&mut inbox, deadline)?;
        self.out.clear();
        for item in inbox.items() {
            let bytes = inbox.bytes(item);
            Counters::bump(&self.counters.frames_in);
            self.counters
                .bytes_in
                .fetch_add(bytes.len() as u64, std::sync::atomic::Ordering::Relaxed);
            if let Err(why) = self.handle(bytes, item.peer) {
                self.counters.reject(why);
            }
        }
        self.inbox = inbox;
        if self.out.is_empty() { Ok(()) } else { self.send_out() }
    }
}

impl ControlService {
    /// One frame from `peer`: checked, then acted on; `Err` is why it was dropped (nothing
    /// changed then).
    fn handle(&mut self, bytes: &[u8], peer: Peer) -> Result<(), Reject> {
        let f = Frame::decode(bytes)?;
        let h = f.header;
        if h.kind.signed() {
            return Err(Reject::Unexpected); // the control unit's own kinds
        }
        let a = h.agent as usize;
        if a >= self.n {
            return Err(Reject::Garbage);
        }
        if matches!(peer, Peer::Agent(t) if t != h.agent) {
            return Err(Reject::Garbage); // on another agent's topic of a broker
        }
        if (h.kind != Kind::Hello) && usize::from(h.m) != self.m && h.kind == Kind::Report {
            return Err(Reject::Garbage);
        }
        let master = &self.keys.master;
        let tagger = self.slots[a]
            .tagger
            .get_or_insert_with(|| Tagger::new(&report_key(master, h.agent)));
        if !tagger.check(f.signed_part, f.trailer) {
            return Err(Reject::BadAuth);
        }
        match h.kind {
            Kind::Hello => self.hello(a, f.hello_nonce(), peer),
            _ if h.session != self.session => Err(Reject::OtherSession),
            _ if self.slots[a].peer.is_none() => Err(Reject::Unexpected),
            Kind::Goodbye if h.step < self.step => Err(Reject::Replay),
            Kind::Goodbye => {
                self.leave(a, false);
                Ok(())
            }
            _ => self.report(a, &f, peer),
        }
    }

    /// A hello: the agent joins (or rejoins, from zero) at this step.
    fn hello(&mut self, a: usize, nonce: u64, peer: Peer) -> Result<(), Reject> {
        let s = &mut self.slots[a];
        if nonce == s.last_nonce && s.peer == Some(peer) {
            // Its welcome was lost: the same welcome again, nothing changes.
            let at = s.joined_at;
            self.writer.welcome(self.session, at, a as u32, nonce, &self.cfg.params);
            self.keys.signing.append(self.writer.buffer());
            self.out.push(0, peer, self.writer.as_slice());
            return Ok(());
        }
        if nonce <= s.last_nonce {
            return Err(Reject::Replay);
        }
        s.last_nonce = nonce;
        if s.peer.is_some() {
            self.leave(a, false); // a restarted agent: its old demand is released
        }
        let (k, lockstep) = (self.step, self.cfg.params.mode == Mode::Lockstep);
        let s = &mut self.slots[a];
        s.peer = Some(peer);
        s.joined_at = k;
        s.last_heard = Some(Instant::now());
        // Its demand at the step it joins is 0: nothing to wait for.
        s.reported = if lockstep { k + 1 } else { k };
        for j in 0..self.m {
            self.column[j * self.n + a] = 0.0;
        }
        self.alive += 1;
        Counters::bump(&self.counters.joins);
        self.counters
            .agents_alive
            .store(self.alive as u64, std::sync::atomic::Ordering::Relaxed);
        self.writer.welcome(self.session, k, a as u32, nonce, &self.cfg.params);
        self.keys.signing.append(self.writer.buffer());
        self.out.push(0, peer, self.writer.as_slice());
        Ok(())
    }

    /// A report of `x(s)` from an agent in the run.
    fn report(&mut self, a: usize, f: &Frame<'_>, peer: Peer) -> Result<(), Reject> {
        let (s, k) = (f.header.step, self.step);
        let lockstep = self.cfg.params.mode == Mode::Lockstep;
        let slot = &mut self.slots[a];
        if lockstep {
            if s > k {
                return Err(Reject::Unexpected);
            }
            if s < k || slot.reported == k + 1 {
                // A copy, or an agent that did not get the bits of step s: send them again
                // (the agent repeats its report only until it has them).
                if s + 1 == k && !self.bits_frame.is_empty() {
                    self.out.push(0, peer, &self.bits_frame);
                    Counters::bump(&self.counters.resends);
                }
                return Err(Reject::Replay);
            }
            if slot.last_heard.is_some_and(|t| t.elapsed() > self.cfg.resend_after) {
                Counters::bump(&self.counters.reports_late);
            }
            slot.reported = k + 1;
            self.pending -= 1;
        } else {
            if s > k {
                return Err(Reject::Unexpected);
            }
            if s <= slot.reported && slot.reported > 0 {
                return Err(Reject::Replay);
            }
            if s < k {
                Counters::bump(&self.counters.reports_late); // fresher than the one held
            }
            slot.reported = s;
        }
        slot.last_heard = Some(Instant::now());
        slot.peer = Some(peer);
        let n = self.n;
        match f.report() {
            Some(values) => {
                for (j, x) in values.enumerate() {
                    self.column[j * n + a] = x;
                }
            }
            None => {
                for j in 0..self.m {
                    self.column[j * n + a] = 0.0;
                }
            }
        }
        Ok(())
    }
}

impl ControlService {
    /// The address agents send to (the transport's endpoint, when it is UDP).
    pub fn local_addr(&self) -> String {
        self.transport.describe()
    }

    /// Ends the service and hands back its transport (for the next run on the same port).
    pub fn into_transport(self) -> Box<dyn Transport> {
        self.transport
    }
}
