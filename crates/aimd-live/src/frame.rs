//! The frames of the live protocol, byte for byte (docs/protocol.md): a fixed header, a
//! body per kind, and a trailer that authenticates everything before it (an HMAC-SHA256 tag
//! on the agents' frames, an Ed25519 signature on the control unit's).
//!
//! Encoding writes into a caller's buffer; decoding checks the layout only (sizes, version,
//! kind, field ranges) and borrows the bytes: [`crate::auth`] checks the trailer and the
//! state machines check session and step. Nothing here allocates.

use crate::counters::Reject;

/// The first four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"AIMD";
/// The protocol version this crate speaks; a frame of any other is rejected.
pub const VERSION: u8 = 1;
/// Largest frame on the wire: one unfragmented datagram on an Ethernet path (1500-byte MTU
/// less the IPv4 and UDP headers).
pub const MAX_FRAME: usize = 1472;
/// Most resources a live run has: its welcome must fit in [`MAX_FRAME`].
pub const MAX_RESOURCES: usize = 32;
/// Most agents a live run has (agent ids are `0..MAX_AGENTS`).
pub const MAX_AGENTS: usize = 1 << 24;
/// The agent field of a frame the control unit sends to every agent.
pub const ALL_AGENTS: u32 = u32::MAX;
/// Bytes of the header every frame starts with.
pub const HEADER: usize = 28;
/// Bytes of an HMAC-SHA256 tag.
pub const MAC: usize = 32;
/// Bytes of an Ed25519 signature.
pub const SIGNATURE: usize = 64;

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Agent -> control unit: join (or rejoin) the run.
    Hello = 1,
    /// Control unit -> one agent: the session, the step it joins at, the run's parameters.
    Welcome = 2,
    /// Control unit -> every agent: the bits of one step.
    Bits = 3,
    /// Agent -> control unit: its demands `x(k)` (or that it does not participate at `k`).
    Report = 4,
    /// Agent -> control unit: it leaves the run.
    Goodbye = 5,
    /// Control unit -> every agent: the run is over (complete, or stopped at this step).
    End = 6,
}

impl Kind {
    fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            1 => Kind::Hello,
            2 => Kind::Welcome,
            3 => Kind::Bits,
            4 => Kind::Report,
            5 => Kind::Goodbye,
            6 => Kind::End,
            _ => return None,
        })
    }

    /// Whether the control unit signs this kind (else the agent's key tags it).
    pub fn signed(self) -> bool {
        matches!(self, Kind::Welcome | Kind::Bits | Kind::End)
    }

    fn trailer(self) -> usize {
        if self.signed() { SIGNATURE } else { MAC }
    }
}

/// The header every frame starts with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// What the frame is.
    pub kind: Kind,
    /// Resources `m` of the run (0 in hello and goodbye).
    pub m: u16,
    /// The session (one run of one control unit); 0 in a hello from an agent that has none.
    pub session: u64,
    /// The step the frame is about.
    pub step: u64,
    /// The agent it is from or for ([`ALL_AGENTS`]: every agent).
    pub agent: u32,
}

/// How the control unit paces the steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Step `k + 1` is decided once every live agent's report of step `k` is in.
    Lockstep,
    /// Steps on a clock of this period (microseconds).
    Periodic {
        /// The step period in microseconds (`>= 1`).
        period_us: u64,
    },
}

/// The public parameters of one resource, as a welcome carries them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResourceParams {
    /// Capacity `C_j`.
    pub capacity: f64,
    /// Additive increase `alpha_j`.
    pub alpha: f64,
    /// Multiplicative decrease `beta_j`.
    pub beta: f64,
    /// `Gamma_j`.
    pub gamma_norm: f64,
    /// Threshold factor `gamma_j` at the start.
    pub threshold: f64,
}

/// The run's parameters an agent needs, as a welcome carries them.
#[derive(Debug, Clone, PartialEq)]
pub struct RunParams {
    /// How the control unit paces the steps.
    pub mode: Mode,
    /// 0 deterministic (D-AIMD), 1 stochastic (S-AIMD), 2 classic.
    pub algorithm: u8,
    /// 0 full averages, 1 a window of `averaging_param` steps, 2 exponential with weight
    /// `f64::from_bits(averaging_param)`.
    pub averaging: u8,
    /// See `averaging`.
    pub averaging_param: u64,
    /// Agents of the run (ids `0..n_agents`).
    pub n_agents: u32,
    /// Feedback delay `d` in steps.
    pub delay: u32,
    /// Steps of the run.
    pub steps: u64,
    /// Seed of S-AIMD's draws.
    pub seed: u64,
    /// Which run of the control unit's scenario file (0-based).
    pub run_index: u16,
    /// The resources (`m` of them).
    pub resources: Vec<ResourceParams>,
}

/// Body bytes of a welcome before its resources.
const WELCOME_FIXED: usize = 8 + 8 + 4 + 4 + 8 + 8 + 8 + 2 + 6;

/// A decoded frame: the header and a view of its body.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The header.
    pub header: Header,
    /// The body (between the header and the trailer).
    pub body: &'a [u8],
    /// Everything the trailer authenticates (header and body).
    pub signed_part: &'a [u8],
    /// The tag or signature.
    pub trailer: &'a [u8],
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_be_bytes([b[i], b[i + 1]])
}
fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_be_bytes(b[i..i + 4].try_into().expect("4 bytes"))
}
fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_be_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}
fn f64_at(b: &[u8], i: usize) -> f64 {
    f64::from_bits(u64_at(b, i))
}

/// The body length of a frame of `kind` for `m` resources.
fn body_len(kind: Kind, m: usize, present: bool) -> usize {
    match kind {
        Kind::Hello => 8,
        Kind::Goodbye => 0,
        Kind::Welcome => WELCOME_FIXED + 40 * m,
        Kind::Bits => m.div_ceil(8),
        Kind::Report => 1 + if present { 8 * m } else { 0 },
        Kind::End => 1,
    }
}

impl<'a> Frame<'a> {
    /// Checks the layout of `bytes` (not its trailer: see [`crate::auth`]) and splits it.
    pub fn decode(bytes: &'a [u8]) -> Result<Self, Reject> {
        if bytes.len() > MAX_FRAME {
            return Err(Reject::Oversized);
        }
        if bytes.len() < 5 {
            return Err(if MAGIC.starts_with(bytes) {
                Reject::Truncated
            } else {
                Reject::Garbage
            });
        }
        if bytes[..4] != MAGIC {
            return Err(Reject::Garbage);
        }
        if bytes[4] != VERSION {
            return Err(Reject::UnknownVersion);
        }
        if bytes.len() < HEADER {
            return Err(Reject::Truncated);
        }
        let kind = Kind::from_byte(bytes[5]).ok_or(Reject::Garbage)?;
        let m = u16_at(bytes, 6);
        let header = Header {
            kind,
            m,
            session: u64_at(bytes, 8),
            step: u64_at(bytes, 16),
            agent: u32_at(bytes, 24),
        };
        let m = usize::from(m);
        let agents_frame = matches!(kind, Kind::Hello | Kind::Goodbye);
        if (agents_frame && m != 0) || (!agents_frame && !(1..=MAX_RESOURCES).contains(&m)) {
            return Err(Reject::Garbage);
        }
        if (kind.signed() && kind != Kind::Welcome) != (header.agent == ALL_AGENTS) {
            return Err(Reject::Garbage);
        }
        if header.agent != ALL_AGENTS && header.agent as usize >= MAX_AGENTS {
            return Err(Reject::Garbage);
        }
        // A report's length depends on its flags byte.
        let present = kind == Kind::Report && bytes.len() > HEADER && bytes[HEADER] & 1 == 1;
        let want = HEADER + body_len(kind, m, present) + kind.trailer();
        if bytes.len() < want {
            return Err(Reject::Truncated);
        }
        if bytes.len() > want {
            return Err(Reject::Oversized);
        }
        let end = want - kind.trailer();
        let frame = Frame {
            header,
            body: &bytes[HEADER..end],
            signed_part: &bytes[..end],
            trailer: &bytes[end..],
        };
        frame.check_body()?;
        Ok(frame)
    }

    /// The body's own rules: flags with no unknown bits, finite non-negative demands,
    /// parameters in range.
    fn check_body(&self) -> Result<(), Reject> {
        let b = self.body;
        let m = usize::from(self.header.m);
        match self.header.kind {
            Kind::Report => {
                if b[0] & !1 != 0 {
                    return Err(Reject::Garbage);
                }
                let ok = (0..b.len().saturating_sub(1) / 8).all(|j| {
                    let x = f64_at(b, 1 + 8 * j);
                    x.is_finite() && x >= 0.0
                });
                if !ok {
                    return Err(Reject::Garbage);
                }
            }
            Kind::End if b[0] & !1 != 0 => return Err(Reject::Garbage),
            Kind::Bits => {
                // Bits past `m` in the last byte are zero.
                let spare = m % 8;
                if spare != 0 && b[b.len() - 1] >> spare != 0 {
                    return Err(Reject::Garbage);
                }
            }
            Kind::Welcome => {
                self.welcome().ok_or(Reject::Garbage)?;
            }
            _ => {}
        }
        Ok(())
    }

    /// A hello's nonce (the agent's clock in microseconds, increasing).
    pub fn hello_nonce(&self) -> u64 {
        u64_at(self.body, 0)
    }

    /// A report's demands (`None`: the agent does not participate at this step).
    pub fn report(&self) -> Option<impl Iterator<Item = f64> + '_> {
        let b = self.body;
        (b[0] & 1 == 1).then(|| (0..usize::from(self.header.m)).map(move |j| f64_at(b, 1 + 8 * j)))
    }

    /// A bits frame's bits.
    pub fn bits(&self) -> impl Iterator<Item = bool> + '_ {
        (0..usize::from(self.header.m)).map(|j| self.body[j / 8] >> (j % 8) & 1 == 1)
    }

    /// Whether an end frame says the run completed.
    pub fn end_complete(&self) -> bool {
        self.body[0] & 1 == 1
    }

    /// A welcome's echoed nonce and parameters (`None`: out of range).
    pub fn welcome(&self) -> Option<(u64, RunParams)> {
        let b = self.body;
        let nonce = u64_at(b, 0);
        let period_us = u64_at(b, 8);
        let n_agents = u32_at(b, 16);
        let delay = u32_at(b, 20);
        let steps = u64_at(b, 24);
        let seed = u64_at(b, 32);
        let averaging_param = u64_at(b, 40);
        let run_index = u16_at(b, 48);
        let (algorithm, averaging, mode) = (b[50], b[51], b[52]);
        if algorithm > 2 || averaging > 2 || mode > 1 || b[53..56] != [0, 0, 0] {
            return None;
        }
        if n_agents == 0 || n_agents as usize > MAX_AGENTS || steps == 0 {
            return None;
        }
        let mode = match mode {
            0 if period_us == 0 => Mode::Lockstep,
            1 if period_us > 0 => Mode::Periodic { period_us },
            _ => return None,
        };
        let resources: Vec<ResourceParams> = b[WELCOME_FIXED..]
            .chunks_exact(40)
            .map(|r| ResourceParams {
                capacity: f64_at(r, 0),
                alpha: f64_at(r, 8),
                beta: f64_at(r, 16),
                gamma_norm: f64_at(r, 24),
                threshold: f64_at(r, 32),
            })
            .collect();
        let finite = resources.iter().all(|r| {
            [r.capacity, r.alpha, r.beta, r.gamma_norm, r.threshold]
                .iter()
                .all(|v| v.is_finite())
        });
        finite.then_some((
            nonce,
            RunParams {
                mode,
                algorithm,
                averaging,
                averaging_param,
                n_agents,
                delay,
                steps,
                seed,
                run_index,
                resources,
            },
        ))
    }
}

/// Writes frames into a buffer: the header and body; [`crate::auth`] appends the trailer.
#[derive(Debug, Default)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// An empty writer (its buffer grows to the largest frame once).
    pub fn new() -> Self {
        Self {
            buf: Vec::with_capacity(MAX_FRAME),
        }
    }

    /// Starts a frame with its header.
    pub fn start(&mut self, h: &Header) -> &mut Self {
        self.buf.clear();
        self.buf.extend_from_slice(&MAGIC);
        self.buf.push(VERSION);
        self.buf.push(h.kind as u8);
        self.buf.extend_from_slice(&h.m.to_be_bytes());
        self.buf.extend_from_slice(&h.session.to_be_bytes());
        self.buf.extend_from_slice(&h.step.to_be_bytes());
        self.buf.extend_from_slice(&h.agent.to_be_bytes());
        self
    }

    /// Appends bytes to the body.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.buf.extend_from_slice(b);
        self
    }

    /// Appends a big-endian `u64`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_be_bytes())
    }

    /// Appends a big-endian IEEE-754 `f64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.u64(v.to_bits())
    }

    /// The frame so far.
    pub fn as_slice(&self) -> &[u8] {
        &self.buf
    }

    /// The frame's buffer, to append the trailer.
    pub fn buffer(&mut self) -> &mut Vec<u8> {
        &mut self.buf
    }

    /// A hello's body.
    pub fn hello(&mut self, session: u64, agent: u32, nonce: u64) -> &mut Self {
        let h = Header {
            kind: Kind::Hello,
            m: 0,
            session,
            step: 0,
            agent,
        };
        self.start(&h).u64(nonce)
    }

    /// A goodbye's body.
    pub fn goodbye(&mut self, session: u64, step: u64, agent: u32) -> &mut Self {
        let h = Header {
            kind: Kind::Goodbye,
            m: 0,
            session,
            step,
            agent,
        };
        self.start(&h)
    }

    /// A report of `x(step)` (`demand`: `None` when the agent does not participate).
    pub fn report(
        &mut self,
        session: u64,
        step: u64,
        agent: u32,
        m: usize,
        demand: Option<&mut dyn Iterator<Item = f64>>,
    ) -> &mut Self {
        let h = Header {
            kind: Kind::Report,
            m: m as u16,
            session,
            step,
            agent,
        };
        self.start(&h);
        match demand {
            None => self.bytes(&[0]),
            Some(values) => {
                self.bytes(&[1]);
                for v in values {
                    self.f64(v);
                }
                self
            }
        }
    }

    /// The bits of `step` to every agent.
    pub fn bits(&mut self, session: u64, step: u64, bits: &[bool]) -> &mut Self {
        let h = Header {
            kind: Kind::Bits,
            m: bits.len() as u16,
            session,
            step,
            agent: ALL_AGENTS,
        };
        self.start(&h);
        let mut packed = [0u8; MAX_RESOURCES / 8];
        for (j, &b) in bits.iter().enumerate() {
            packed[j / 8] |= u8::from(b) << (j % 8);
        }
        self.bytes(&packed[..bits.len().div_ceil(8)])
    }

    /// The end of the run at `step`.
    pub fn end(&mut self, session: u64, step: u64, m: usize, complete: bool) -> &mut Self {
        let h = Header {
            kind: Kind::End,
            m: m as u16,
            session,
            step,
            agent: ALL_AGENTS,
        };
        self.start(&h).bytes(&[u8::from(complete)])
    }

    /// A welcome for `agent`, joining at `step`, answering the hello with `nonce`.
    pub fn welcome(&mut self, session: u64, step: u64, agent: u32, nonce: u64, p: &RunParams) -> &mut Self {
        let h = Header {
            kind: Kind::Welcome,
            m: p.resources.len() as u16,
            session,
            step,
            agent,
        };
        let (mode, period) = match p.mode {
            Mode::Lockstep => (0, 0),
            Mode::Periodic { period_us } => (1, period_us),
        };
        self.start(&h).u64(nonce).u64(period);
        self.bytes(&p.n_agents.to_be_bytes()).bytes(&p.delay.to_be_bytes());
        self.u64(p.steps).u64(p.seed).u64(p.averaging_param);
        self.bytes(&p.run_index.to_be_bytes());
        self.bytes(&[p.algorithm, p.averaging, mode, 0, 0, 0]);
        for r in &p.resources {
            self.f64(r.capacity)
                .f64(r.alpha)
                .f64(r.beta)
                .f64(r.gamma_norm)
                .f64(r.threshold);
        }
        self
    }
}
