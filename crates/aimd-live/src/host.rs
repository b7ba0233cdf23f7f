//! The agents' side: a [`Fleet`] of agents on this machine, each with its own endpoint and
//! report key, whose state moves in one engine that takes its bits from the control unit
//! ([`aimd_core::Engine::new_remote`]), and an [`Agent`]: one agent with a cost of its own.
//!
//! A fleet checks each bits frame's signature once however many agents it hosts: every
//! endpoint's copy of a step's frame is compared with the one verified (docs/protocol.md,
//! "Agents").

use crate::auth::{Public, Secret, Tagger};
use crate::counters::{Counters, Reject};
use crate::frame::{Frame, Kind, Mode, RunParams, Writer};
use crate::transport::{Batch, Peer, Transport};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

mod agent;
mod step;

pub use agent::{Agent, Connect, MakeAgents};
pub use step::FleetSource;

/// How long a fleet waits, and when it asks again.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Reports (or hellos) sent again after this long without an answer.
    pub resend_after: Duration,
    /// Nothing valid from the control unit for this long: it is taken to be gone, and the
    /// agents say hello again (a restarted control unit welcomes them to its new session).
    pub rejoin_after: Duration,
    /// Joining fails after this long without a welcome.
    pub join_timeout: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            resend_after: Duration::from_millis(200),
            rejoin_after: Duration::from_secs(2),
            join_timeout: Duration::from_secs(10),
        }
    }
}

/// A session joined: its id, the step the agents join at and the run's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Joined {
    /// The session id.
    pub session: u64,
    /// The step the agents join at (0: the start of the run).
    pub step: u64,
    /// The run's parameters.
    pub params: RunParams,
}

/// Why the agents' side stopped.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// The sockets failed.
    #[error("network: {0}")]
    Transport(#[from] std::io::Error),
    /// No welcome came in time.
    #[error(
        "no welcome from the control unit at {addr} within {seconds} s for {missing} of {agents} agents: is \
         `aimd-cli serve` running there, and are these agents' keys (agents.keys) derived from its master \
         key?{signature}"
    )]
    NoWelcome {
        /// The control unit's address.
        addr: String,
        /// The timeout.
        seconds: f64,
        /// Agents without a welcome.
        missing: usize,
        /// Agents joining.
        agents: usize,
        /// What bad signatures said, if any came.
        signature: String,
    },
    /// The engine refused the run (its parameters, a non-finite value).
    #[error("{0}")]
    Run(String),
    /// The control unit stopped answering.
    #[error("the control unit at {addr} stopped answering at step {step} (nothing for {seconds} s)")]
    Silent {
        /// Its address.
        addr: String,
        /// The step.
        step: u64,
        /// How long.
        seconds: f64,
    },
}

/// Agents `first .. first + n` on this machine, endpoint `i` being agent `first + i`.
pub struct Fleet {
    transport: Box<dyn Transport>,
    control: Peer,
    /// Where the control unit is, for messages.
    control_name: String,
    first: u32,
    taggers: Vec<Tagger>,
    public: Public,
    /// What this side counts.
    pub counters: Arc<Counters>,
    timing: Timing,
    session: u64,
    m: usize,
    mode: Mode,
    nonces: Vec<u64>,
    writer: Writer,
    out: Batch,
    inbox: Batch,
    /// The bits frame verified for the current step (its bytes) and its step.
    verified: Vec<u8>,
    verified_step: Option<u64>,
    /// Per endpoint: `k + 1` once it holds the bits of step `k`.
    have: Vec<u64>,
    /// Steps below this are passed over with zero bits and no traffic (agents joining a run
    /// in progress, absent until then).
    pub join_step: u64,
    /// The control unit ended the run: `(step, complete)`.
    pub ended: Option<(u64, bool)>,
    /// The control unit restarted: the new session the agents were welcomed to.
    pub restarted: Option<Joined>,
    /// A signal asked this side to stop.
    pub interrupted: bool,
    /// The error that ended the run, if one did.
    pub error: Option<FleetError>,
    last_valid: Instant,
    /// Periodic: the last bits frame taken, its step and when it came (the clock the
    /// agents expect the next ones by).
    last_bits: Option<(u64, Instant)>,
    stop: Arc<dyn Fn() -> bool + Send + Sync>,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet")
            .field("first", &self.first)
            .field("agents", &self.taggers.len())
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

fn now_micros() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(1, |d| d.as_micros() as u64)
}

impl Fleet {
    /// Agents `first ..` with their report `keys` (one per endpoint of `transport`), talking
    /// to the control unit at `control` (its UDP address, or [`Peer::Control`] through a
    /// broker), checking its frames with `public`. `stop()` is polled while waiting (a
    /// signal).
    pub fn new(
        transport: Box<dyn Transport>,
        control: impl Into<Peer>,
        first: u32,
        keys: &[&Secret],
        public: Public,
        timing: Timing,
        stop: Arc<dyn Fn() -> bool + Send + Sync>,
    ) -> Self {
        let n = keys.len();
        assert_eq!(transport.endpoints(), n, "one endpoint per agent");
        let control = control.into();
        let control_name = match control {
            Peer::Udp(a) => a.to_string(),
            _ => transport.describe(),
        };
        Self {
            transport,
            control,
            control_name,
            first,
            taggers: keys.iter().map(|k| Tagger::new(k)).collect(),
            public,
            counters: Arc::new(Counters::default()),
            timing,
            session: 0,
            m: 0,
            mode: Mode::Lockstep,
            nonces: vec![0; n],
            writer: Writer::new(),
            out: Batch::new(),
            inbox: Batch::new(),
            verified: Vec::new(),
            verified_step: None,
            have: vec![0; n],
            join_step: 0,
            ended: None,
            restarted: None,
            interrupted: false,
            error: None,
            last_valid: Instant::now(),
            last_bits: None,
            stop,
        }
    }

    /// Agents hosted.
    pub fn len(&self) -> usize {
        self.taggers.len()
    }

    /// Whether it hosts no agent.
    pub fn is_empty(&self) -> bool {
        self.taggers.is_empty()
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

    /// Sends a hello from every endpoint `e` with `want(e)`: with a new nonce when
    /// `fresh` (a new join), else the last one again (a control unit that welcomed it
    /// already sends the same welcome again; a restarted one welcomes it anew).
    fn hellos(&mut self, fresh: bool, want: impl Fn(usize) -> bool) -> std::io::Result<()> {
        self.out.clear();
        let base = now_micros();
        for e in 0..self.len() {
            if !want(e) {
                continue;
            }
            if fresh {
                self.nonces[e] = (base + e as u64).max(self.nonces[e] + 1);
            }
            self.writer.hello(self.session, self.first + e as u32, self.nonces[e]);
            self.taggers[e].append(self.writer.buffer());
            self.out.push(e as u32, self.control, self.writer.as_slice());
        }
        self.send_out()
    }

    /// Joins every agent to the control unit's current session: hellos until each has its
    /// welcome (all for one session).
    pub fn join(&mut self) -> Result<Joined, FleetError> {
        let deadline = Instant::now() + self.timing.join_timeout;
        let mut welcomed: Vec<Option<Joined>> = vec![None; self.len()];
        let mut bad_signatures = 0u64;
        self.hellos(true, |_| true)?;
        let mut resend = Instant::now() + self.timing.resend_after;
        loop {
            if let Some(session) = welcomed.iter().flatten().map(|j| j.session).max()
                && welcomed
                    .iter()
                    .all(|w| w.as_ref().is_some_and(|j| j.session == session))
            {
                let step = welcomed.iter().flatten().map(|j| j.step).min().unwrap_or(0);
                let j = welcomed[0].take().expect("every agent welcomed");
                return Ok(self.joined(Joined { step, ..j }));
            }
            if (self.stop)() {
                self.interrupted = true;
                return Err(FleetError::Transport(std::io::Error::other("interrupted")));
            }
            let now = Instant::now();
            if now >= deadline {
                let missing = welcomed.iter().filter(|w| w.is_none()).count();
                return Err(self.no_welcome(missing, bad_signatures));
            }
            if now >= resend {
                let newest = welcomed.iter().flatten().map(|j| j.session).max();
                self.hellos(false, |e| {
                    welcomed[e].as_ref().map(|j| j.session) != newest || newest.is_none()
                })?;
                resend = now + self.timing.resend_after;
            }
            self.inbox.clear();
            let mut inbox = std::mem::take(&mut self.inbox);
            self.transport.recv(&mut inbox, resend.min(deadline))?;
            for item in inbox.items() {
                match self.welcome_of(item.endpoint as usize, inbox.bytes(item)) {
                    Ok(j) => welcomed[item.endpoint as usize] = Some(j),
                    Err(Reject::BadAuth) => {
                        bad_signatures += 1;
                        self.counters.reject(Reject::BadAuth);
                    }
                    Err(why) => self.counters.reject(why),
                }
            }
            self.inbox = inbox;
        }
    }

    fn no_welcome(&self, missing: usize, bad_signatures: u64) -> FleetError {
        let signature = if bad_signatures > 0 {
            format!(
                " {bad_signatures} answer(s) carried a signature that control.pub does not verify: the public \
                 key is not this control unit's"
            )
        } else {
            String::new()
        };
        FleetError::NoWelcome {
            addr: self.control_name.clone(),
            seconds: self.timing.join_timeout.as_secs_f64(),
            missing,
            agents: self.len(),
            signature,
        }
    }

    fn joined(&mut self, j: Joined) -> Joined {
        self.session = j.session;
        self.m = j.params.resources.len();
        self.mode = j.params.mode;
        self.join_step = j.step;
        self.have.fill(j.step);
        self.verified_step = None;
        self.ended = None;
        self.restarted = None;
        self.last_valid = Instant::now();
        self.last_bits = None;
        j
    }

    /// A welcome for endpoint `e` answering its last hello, or why not.
    fn welcome_of(&mut self, e: usize, bytes: &[u8]) -> Result<Joined, Reject> {
        Counters::bump(&self.counters.frames_in);
        let f = Frame::decode(bytes)?;
        if f.header.kind != Kind::Welcome {
            return Err(if f.header.kind.signed() {
                Reject::OtherSession
            } else {
                Reject::Unexpected
            });
        }
        let (nonce, params) = f.welcome().ok_or(Reject::Garbage)?;
        if f.header.agent != self.first + e as u32 || nonce != self.nonces[e] {
            return Err(Reject::Replay);
        }
        if !self.public.check(f.signed_part, f.trailer) {
            return Err(Reject::BadAuth);
        }
        Ok(Joined {
            session: f.header.session,
            step: f.header.step,
            params,
        })
    }
}
