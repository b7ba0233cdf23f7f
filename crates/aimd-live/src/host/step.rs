//! One step of a fleet: its agents' reports out, the step's bits in.

use super::{Fleet, FleetError, Joined};
use crate::counters::{Counters, Reject};
use crate::frame::{Frame, Kind, Mode};
use aimd_core::{BitSource, Exchange};
use std::ops::ControlFlow;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What one received frame meant.
enum Took {
    Nothing,
    Ended,
    Restarted,
}

impl Fleet {
    /// Sends the reports of `x(k)` of every endpoint with `want(e)`.
    fn reports(&mut self, now: &Exchange<'_>, want: &dyn Fn(usize) -> bool) -> std::io::Result<()> {
        self.out.clear();
        let n = self.len();
        for e in (0..n).filter(|&e| want(e)) {
            let live = now.active.is_none_or(|a| a[e]);
            let mut values = (0..self.m).map(|j| now.demand[j * n + e]);
            let demand: Option<&mut dyn Iterator<Item = f64>> = if live { Some(&mut values) } else { None };
            self.writer
                .report(self.session, now.step, self.first + e as u32, self.m, demand);
            self.taggers[e].append(self.writer.buffer());
            self.out.push(e as u32, self.control, self.writer.as_slice());
        }
        self.send_out()
    }

    /// The bits of step `now.step` for every agent: reports out, then frames in until every
    /// endpoint has the step's bits; `Break` when the run ended, the control unit restarted
    /// or a signal came (see the fields).
    pub fn exchange(&mut self, now: &Exchange<'_>, bits: &mut [bool]) -> Result<ControlFlow<()>, FleetError> {
        let k = now.step;
        if k < self.join_step {
            bits.fill(false); // absent until the step the agents joined at
            return Ok(ControlFlow::Continue(()));
        }
        self.reports(now, &|_| true)?;
        let mut resend = Instant::now() + self.timing.resend_after;
        loop {
            if self.have.iter().all(|&h| h > k) || self.newer_than(k) {
                break;
            }
            let lost_at = self.lost_at(k);
            if lost_at.is_some_and(|t| Instant::now() >= t) {
                break; // periodic: these bits are lost; the report of k + 1 must be on time
            }
            if (self.stop)() {
                self.interrupted = true;
                return Ok(ControlFlow::Break(()));
            }
            let at = Instant::now();
            if at >= resend {
                if at.duration_since(self.last_valid) > self.timing.rejoin_after {
                    // The control unit may have restarted: a new one welcomes a hello.
                    let have = self.have.clone();
                    self.hellos(false, |e| have[e] <= k)?;
                    self.last_valid = at;
                } else {
                    let have = self.have.clone();
                    self.reports(now, &|e| have[e] <= k)?;
                }
                resend = at + self.timing.resend_after;
            }
            let until = lost_at.map_or(resend, |t| t.min(resend));
            match self.receive(k, until)? {
                Took::Nothing => {}
                Took::Ended | Took::Restarted => return Ok(ControlFlow::Break(())),
            }
        }
        if self.verified_step == Some(k) {
            let f = Frame::decode(&self.verified).expect("verified before");
            for (b, v) in bits.iter_mut().zip(f.bits()) {
                *b = v;
            }
        } else {
            // Periodic: this step's bits were lost (a later step's came): no event heard.
            bits.fill(false);
            Counters::bump(&self.counters.bits_missed);
        }
        Ok(ControlFlow::Continue(()))
    }

    /// Periodic: when the bits of step `k` count as lost, three quarters of a period after they were due
    /// by the clock of the last bits taken (`None`: lockstep, or none taken yet).
    fn lost_at(&self, k: u64) -> Option<Instant> {
        let Mode::Periodic { period_us } = self.mode else {
            return None;
        };
        let (s, at) = self.last_bits?;
        let period = std::time::Duration::from_micros(period_us);
        let ahead = u32::try_from(k.saturating_sub(s)).unwrap_or(u32::MAX);
        Some(at + period * ahead + period * 3 / 4)
    }

    /// Periodic: a later step's bits came, so this step's are lost.
    fn newer_than(&self, k: u64) -> bool {
        matches!(self.mode, Mode::Periodic { .. }) && self.verified_step.is_some_and(|s| s > k)
    }

    /// Receives until `deadline` and takes every frame.
    fn receive(&mut self, k: u64, deadline: Instant) -> Result<Took, FleetError> {
        let mut inbox = std::mem::take(&mut self.inbox);
        inbox.clear();
        let r = self.transport.recv(&mut inbox, deadline);
        let mut took = Took::Nothing;
        for item in inbox.items() {
            match self.take(item.endpoint as usize, inbox.bytes(item), k) {
                Ok(Took::Nothing) => {}
                Ok(t) => took = t,
                Err(why) => self.counters.reject(why),
            }
        }
        self.inbox = inbox;
        r?;
        Ok(took)
    }

    /// One frame at endpoint `e` while waiting for the bits of step `k`.
    fn take(&mut self, e: usize, bytes: &[u8], k: u64) -> Result<Took, Reject> {
        Counters::bump(&self.counters.frames_in);
        self.counters
            .bytes_in
            .fetch_add(bytes.len() as u64, std::sync::atomic::Ordering::Relaxed);
        // The copy of a frame verified already: the same bytes, no second signature check.
        if bytes == self.verified.as_slice() {
            if let Some(s) = self.verified_step {
                self.have[e] = self.have[e].max(s + 1);
            }
            self.last_valid = Instant::now();
            return Ok(Took::Nothing);
        }
        let f = Frame::decode(bytes)?;
        let h = f.header;
        if !h.kind.signed() {
            return Err(Reject::Unexpected);
        }
        if h.kind == Kind::Welcome {
            return self.rewelcome(e, bytes);
        }
        // The cheap checks first: a stale copy costs no signature check.
        if h.session != self.session {
            return Err(Reject::OtherSession);
        }
        if usize::from(h.m) != self.m {
            return Err(Reject::Garbage);
        }
        let periodic = matches!(self.mode, Mode::Periodic { .. });
        if h.kind == Kind::Bits && (h.step < k || (h.step > k && !periodic)) {
            return Err(if h.step < k { Reject::Replay } else { Reject::Unexpected });
        }
        if !self.public.check(f.signed_part, f.trailer) {
            return Err(Reject::BadAuth);
        }
        self.last_valid = Instant::now();
        if h.kind == Kind::End {
            self.ended = Some((h.step, f.end_complete()));
            return Ok(Took::Ended);
        }
        self.verified.clear();
        self.verified.extend_from_slice(bytes);
        self.verified_step = Some(h.step);
        self.have[e] = h.step + 1;
        if periodic {
            self.last_bits = Some((h.step, Instant::now()));
        }
        Ok(Took::Nothing)
    }

    /// A welcome while running: a restarted control unit's new session.
    fn rewelcome(&mut self, e: usize, bytes: &[u8]) -> Result<Took, Reject> {
        let j = self.welcome_of(e, bytes)?;
        if j.session == self.session {
            return Err(Reject::Replay);
        }
        self.restarted = Some(j);
        Ok(Took::Restarted)
    }

    /// After the last step: the reports of `x(K)` until the control unit ends the run;
    /// whether it says the run completed.
    pub fn finish(&mut self, now: &Exchange<'_>) -> Result<bool, FleetError> {
        let started = Instant::now();
        while self.ended.is_none() && self.restarted.is_none() {
            if (self.stop)() {
                self.interrupted = true;
                return Ok(false);
            }
            if started.elapsed() > self.timing.rejoin_after * 2 {
                return Err(FleetError::Silent {
                    addr: self.control_name.clone(),
                    step: now.step,
                    seconds: started.elapsed().as_secs_f64(),
                });
            }
            self.reports(now, &|_| true)?;
            let deadline = Instant::now() + self.timing.resend_after;
            self.receive(now.step, deadline)?;
        }
        self.say_goodbye()?;
        Ok(self.ended.is_some_and(|(_, complete)| complete))
    }

    /// After the end: a goodbye from every agent, so the control unit stops answering.
    pub fn say_goodbye(&mut self) -> std::io::Result<()> {
        match self.ended {
            Some((k, _)) => self.goodbye(k),
            None => Ok(()),
        }
    }

    /// Tells the control unit that every agent leaves at step `k`.
    pub fn goodbye(&mut self, k: u64) -> std::io::Result<()> {
        self.out.clear();
        for e in 0..self.len() {
            self.writer.goodbye(self.session, k, self.first + e as u32);
            self.taggers[e].append(self.writer.buffer());
            self.out.push(e as u32, self.control, self.writer.as_slice());
        }
        self.send_out()
    }

    /// Starts over in a new session (after a restart of the control unit).
    pub fn adopt(&mut self, j: Joined) -> Joined {
        self.joined(j)
    }
}

/// A fleet as an engine's [`BitSource`]: shared, so that its owner reaches it after the run.
pub struct FleetSource(pub Arc<Mutex<Fleet>>);

impl BitSource for FleetSource {
    fn bits(&mut self, now: &Exchange<'_>, bits: &mut [bool]) -> aimd_core::Result<ControlFlow<()>> {
        let mut fleet = self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        match fleet.exchange(now, bits) {
            Ok(flow) => Ok(flow),
            Err(e) => {
                // The owner reports it; the run ends here with what it has.
                fleet.error = Some(e);
                Ok(ControlFlow::Break(()))
            }
        }
    }
}
