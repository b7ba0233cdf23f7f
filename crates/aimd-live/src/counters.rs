//! What each side counts: every frame it drops, by reason, and the live state of the run
//! (agents alive, reports late or missing), shared with the metrics endpoint.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Why a frame was dropped. No dropped frame changes any state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// Shorter than its header or than its kind's layout.
    Truncated,
    /// Longer than [`crate::frame::MAX_FRAME`] or than its kind's layout.
    Oversized,
    /// A protocol version this side does not speak.
    UnknownVersion,
    /// Not a frame of this protocol, or a field out of range (bad magic, unknown kind,
    /// unknown flags, a non-finite or negative demand, an agent id past the run's).
    Garbage,
    /// Its HMAC tag or Ed25519 signature does not check.
    BadAuth,
    /// Authentic, but of another session (a run before a restart, another run).
    OtherSession,
    /// Authentic, of this session, but for a step already past (or a hello older than the
    /// agent's last): a replay or a copy that arrived twice.
    Replay,
    /// Authentic and current, but not what this side expects now (a frame of the wrong
    /// direction, a report from an agent not in the run, a step ahead of this one).
    Unexpected,
}

impl Reject {
    /// Every reason, in the order of the counters.
    pub const ALL: [Reject; 8] = [
        Reject::Truncated,
        Reject::Oversized,
        Reject::UnknownVersion,
        Reject::Garbage,
        Reject::BadAuth,
        Reject::OtherSession,
        Reject::Replay,
        Reject::Unexpected,
    ];

    /// The reason's name in summaries and metrics.
    pub fn name(self) -> &'static str {
        match self {
            Reject::Truncated => "truncated",
            Reject::Oversized => "oversized",
            Reject::UnknownVersion => "unknown_version",
            Reject::Garbage => "garbage",
            Reject::BadAuth => "bad_auth",
            Reject::OtherSession => "other_session",
            Reject::Replay => "replay",
            Reject::Unexpected => "unexpected",
        }
    }
}

/// A side's counters, readable from any thread while the run goes on.
#[derive(Debug, Default)]
pub struct Counters {
    rejected: [AtomicU64; 8],
    /// Frames received (accepted or not).
    pub frames_in: AtomicU64,
    /// Frames sent.
    pub frames_out: AtomicU64,
    /// Bytes received and sent.
    pub bytes_in: AtomicU64,
    /// Bytes sent.
    pub bytes_out: AtomicU64,
    /// Agents in the run now (control unit).
    pub agents_alive: AtomicU64,
    /// Agents that joined (hello accepted), over the run.
    pub joins: AtomicU64,
    /// Agents that left: goodbye or timeout, over the run.
    pub leaves: AtomicU64,
    /// Agents that timed out (counted as leaving).
    pub timeouts: AtomicU64,
    /// Reports that arrived only after their bits were sent again (lockstep), or after
    /// their step had been decided (periodic: then not used).
    pub reports_late: AtomicU64,
    /// Agent-steps without a report in time (periodic: the last report held; lockstep:
    /// an agent that timed out at that step).
    pub reports_missing: AtomicU64,
    /// Bits frames sent again to agents that had not reported.
    pub resends: AtomicU64,
    /// The step the run is at.
    pub step: AtomicU64,
    /// Steps whose bits an agent did not receive in time (agents side, periodic).
    pub bits_missed: AtomicU64,
}

impl Counters {
    /// Counts a dropped frame.
    pub fn reject(&self, why: Reject) {
        self.rejected[why as usize].fetch_add(1, Relaxed);
    }

    /// Dropped frames of one reason so far.
    pub fn rejected(&self, why: Reject) -> u64 {
        self.rejected[why as usize].load(Relaxed)
    }

    /// Dropped frames of every reason so far, `(name, count)`.
    pub fn rejections(&self) -> Vec<(&'static str, u64)> {
        Reject::ALL.iter().map(|&r| (r.name(), self.rejected(r))).collect()
    }

    /// Adds one to a counter.
    pub fn bump(c: &AtomicU64) {
        c.fetch_add(1, Relaxed);
    }

    /// A counter's value.
    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Relaxed)
    }
}
