//! Capacities that move with the step (docs/model.md section 2.3): `C_j(k)` per resource,
//! from piecewise-constant changes, linear ramps or a trace, times an optional periodic
//! profile; and the band that says when the averages are back on the optimum after a change.
//!
//! The schedule is plain data, compiled once into per-resource knots so that the control
//! unit's per-step read is a comparison against the next knot (a [`Cursor`]), never a
//! search. Values of a periodic profile are a function of `k mod period`, so they repeat
//! bit for bit from period to period: an optimum solved for one is reused for the next.
//!
//! - `raw.rs`: the `capacity` key as written (TOML, Python dicts), checked and compiled;
//! - `trace.rs`: a trace file (`step,<resource>,...`), read under the input bounds.

mod raw;
mod trace;

pub use raw::RawCapacity;

use crate::error::{AimdError, Result, check};
use serde::{Deserialize, Serialize};

/// Most knots a schedule holds over all resources (a trace's rows times its resources).
pub const MAX_CAPACITY_KNOTS: usize = 10_000_000;

/// Longest period of a periodic profile, in steps.
pub const MAX_PERIOD: u64 = 1 << 40;

/// The default band: a change has settled once every resource's relative distance of the
/// averages to the optimum in force (`Distance::mean_rel`) is at most this.
pub const DEFAULT_BAND: f64 = 0.05;

/// One point of a resource's capacity: from `step` on the capacity is `value` (a jump),
/// or, with `ramp`, it moved linearly from the previous knot's value at the previous knot's
/// step to `value` at `step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Knot {
    /// The step at which the capacity is `value`.
    pub step: u64,
    /// `C_j` at `step`, `> 0`.
    pub value: f64,
    /// The capacity moved linearly to `value` since the previous knot.
    pub ramp: bool,
}

/// A periodic profile: every capacity times `1 + amplitude_j * sin(2 pi ((k + phase) mod
/// period) / period)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Periodic {
    /// Steps per period, in `2..=2^40`.
    pub period: u64,
    /// Relative amplitude per resource, in `[0, 1)`.
    pub amplitude: Vec<f64>,
    /// Shift in steps, in `0..period`: the profile is at its mean rising at `k = period - phase`.
    pub phase: u64,
}

/// A change of the capacities the tracking measures settle from: the capacity moved
/// during `start..=end` (a jump: `start == end`) and holds from `end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Change {
    /// First step of the move.
    pub start: u64,
    /// The step from which the new capacity holds.
    pub end: u64,
}

/// Per-resource capacities `C_j(k)` over a run. The default holds every `C_j` constant:
/// the control unit, the records and every output are then exactly those of a run
/// without one.
///
/// ```
/// # use aimd_core::{CapacitySchedule, Knot};
/// let s = CapacitySchedule::from_knots(vec![vec![Knot { step: 10, value: 7.0, ramp: false }]], None)?;
/// let mut c = [0.0];
/// s.fill(&[10.0], 9, &mut c);
/// assert_eq!(c, [10.0]); // the scenario's C_j before the first knot
/// s.fill(&[10.0], 10, &mut c);
/// assert_eq!(c, [7.0]);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CapacitySchedule {
    /// Per resource, its knots in increasing step order (none: `C_j` until the profile).
    knots: Vec<Vec<Knot>>,
    periodic: Option<Periodic>,
    /// The settling band of the tracking measures (`None`: [`DEFAULT_BAND`]).
    band: Option<f64>,
}

impl CapacitySchedule {
    /// A schedule from per-resource knots (each list in strictly increasing step order,
    /// values finite and `> 0`, the first knot not a ramp) and an optional profile.
    pub fn from_knots(knots: Vec<Vec<Knot>>, periodic: Option<Periodic>) -> Result<Self> {
        let s = Self {
            knots,
            periodic,
            band: None,
        };
        s.check_shape()?;
        Ok(s)
    }

    /// The same schedule with the settling band `band` in `(0, 1]`.
    pub fn with_band(mut self, band: f64) -> Result<Self> {
        self.band = Some(check::threshold("capacity.band", band)?);
        Ok(self)
    }

    /// Whether every capacity stays the scenario's `C_j` (the default).
    pub fn is_constant(&self) -> bool {
        self.knots.iter().all(Vec::is_empty) && self.periodic.is_none()
    }

    /// The settling band.
    pub fn band(&self) -> f64 {
        self.band.unwrap_or(DEFAULT_BAND)
    }

    /// The knots of each resource.
    pub fn knots(&self) -> &[Vec<Knot>] {
        &self.knots
    }

    /// The periodic profile, if any.
    pub fn periodic(&self) -> Option<&Periodic> {
        self.periodic.as_ref()
    }

    /// Checks the schedule for `m` resources. Knots past a run's last step are never
    /// reached and not refused here (an [`Engine`](crate::Engine) has no last step); the
    /// scenario file and the Python dicts refuse them as the typos they are there.
    pub fn validate(&self, m: usize) -> Result<()> {
        if self.is_constant() {
            return Ok(());
        }
        if !self.knots.is_empty() && self.knots.len() != m {
            return Err(AimdError::input(
                "capacity",
                format!("knots for {} resources given, the scenario has {m}", self.knots.len()),
            ));
        }
        self.check_shape()?;
        if let Some(p) = &self.periodic
            && p.amplitude.len() != m
        {
            return Err(AimdError::input(
                "capacity.periodic.amplitude",
                format!("{} values given, expected one per resource ({m})", p.amplitude.len()),
            ));
        }
        if let Some(b) = self.band {
            check::threshold("capacity.band", b)?;
        }
        Ok(())
    }

    fn check_shape(&self) -> Result<()> {
        let total: usize = self.knots.iter().map(Vec::len).sum();
        if total > MAX_CAPACITY_KNOTS {
            return Err(AimdError::parameter(
                "capacity",
                format!("{total} changes"),
                format!("at most {MAX_CAPACITY_KNOTS} over all resources"),
            ));
        }
        for (j, ks) in self.knots.iter().enumerate() {
            for (i, k) in ks.iter().enumerate() {
                if !(k.value.is_finite() && k.value > 0.0) {
                    return Err(AimdError::input(
                        "capacity",
                        format!(
                            "resource {j}'s capacity at step {} is {}: expected a finite capacity > 0",
                            k.step, k.value
                        ),
                    ));
                }
                if i == 0 && k.ramp {
                    return Err(AimdError::input("capacity", "a ramp needs a knot before it"));
                }
                if i > 0 && k.step <= ks[i - 1].step {
                    return Err(AimdError::input(
                        "capacity",
                        format!(
                            "resource {j}'s changes are not in increasing step order ({} after {})",
                            k.step,
                            ks[i - 1].step
                        ),
                    ));
                }
            }
        }
        if let Some(p) = &self.periodic {
            if !(2..=MAX_PERIOD).contains(&p.period) {
                return Err(AimdError::parameter(
                    "capacity.periodic.period",
                    p.period,
                    format!("an integer in 2..={MAX_PERIOD}"),
                ));
            }
            if p.phase >= p.period {
                return Err(AimdError::parameter(
                    "capacity.periodic.phase",
                    p.phase,
                    format!("an integer in 0..{}", p.period),
                ));
            }
            for (j, &a) in p.amplitude.iter().enumerate() {
                check::beta(format!("capacity.periodic.amplitude[{j}]"), a)?;
            }
        }
        Ok(())
    }

    /// `C_j(k)` of every resource into `out`, `base` being the scenario's `C_j` (what holds
    /// before a resource's first knot). A search per resource; the control unit reads
    /// through a [`Cursor`] instead.
    pub fn fill(&self, base: &[f64], k: u64, out: &mut [f64]) {
        let wave = self.wave(k);
        for (j, o) in out.iter_mut().enumerate() {
            let ks = self.knots.get(j).map_or(&[][..], Vec::as_slice);
            let next = ks.partition_point(|x| x.step <= k);
            *o = self.value(j, base[j], ks, next, k, wave);
        }
    }

    /// The profile's `sin(2 pi ((k + phase) mod period) / period)` at `k`, the same for
    /// every resource (0 without a profile).
    #[inline]
    fn wave(&self, k: u64) -> f64 {
        match &self.periodic {
            None => 0.0,
            Some(p) => {
                let phase = ((k % p.period + p.phase) % p.period) as f64 / p.period as f64;
                (std::f64::consts::TAU * phase).sin()
            }
        }
    }

    /// Resource `j`'s capacity at `k`, `next` being the index of its first knot after `k`
    /// and `wave` the profile's [`wave`](Self::wave) at `k`.
    #[inline]
    fn value(&self, j: usize, base: f64, ks: &[Knot], next: usize, k: u64, wave: f64) -> f64 {
        let held = if next == 0 { base } else { ks[next - 1].value };
        let c = match ks.get(next) {
            Some(to) if to.ramp && next > 0 => {
                let from = &ks[next - 1];
                let t = (k - from.step) as f64 / (to.step - from.step) as f64;
                held + (to.value - held) * t
            }
            _ => held,
        };
        match &self.periodic {
            None => c,
            Some(p) => c * (1.0 + p.amplitude[j] * wave),
        }
    }

    /// The changes the tracking measures settle from, in order of their `end`: every jump
    /// and every ramp of any resource (a periodic profile never holds still and adds none).
    /// Knots that change nothing (a trace row repeating the values before it) are not
    /// changes.
    pub fn changes(&self, base: &[f64]) -> Vec<Change> {
        let mut out: Vec<Change> = Vec::new();
        for (j, ks) in self.knots.iter().enumerate() {
            let mut held = base.get(j).copied().unwrap_or(f64::NAN);
            let mut prev_step = 0;
            for k in ks {
                if k.value != held {
                    let start = if k.ramp { prev_step } else { k.step };
                    out.push(Change { start, end: k.step });
                }
                held = k.value;
                prev_step = k.step;
            }
        }
        out.sort_by_key(|c| (c.end, c.start));
        out.dedup_by_key(|c| c.end);
        out
    }
}

/// Reads a [`CapacitySchedule`] step after step: each read moves past the knots reached,
/// so a run's reads cost a comparison per resource.
#[derive(Debug, Clone)]
pub struct Cursor {
    schedule: std::sync::Arc<CapacitySchedule>,
    base: Vec<f64>,
    next: Vec<usize>,
    last: u64,
    /// The capacities last filled hold for every step before this one (no profile, no
    /// ramp in progress): reads until then change nothing.
    holds_until: u64,
}

impl Cursor {
    /// A cursor at step 0 of `schedule` over the scenario's capacities `base`.
    pub fn new(schedule: std::sync::Arc<CapacitySchedule>, base: Vec<f64>) -> Self {
        let next = vec![0; base.len()];
        Self {
            schedule,
            base,
            next,
            last: 0,
            holds_until: 0,
        }
    }

    /// `C_j(k)` into `out`, returning whether it may differ from what the last call wrote
    /// there (`false`: `out` already holds `C_j(k)`, untouched). Steps are read in
    /// increasing order; an earlier step is found by a search (still correct).
    pub fn fill(&mut self, k: u64, out: &mut [f64]) -> bool {
        if k >= self.last && k < self.holds_until {
            self.last = k;
            return false;
        }
        if k < self.last {
            self.next.iter_mut().for_each(|n| *n = 0);
        }
        self.last = k;
        let s = &*self.schedule;
        let mut holds_until = if s.periodic.is_some() { k + 1 } else { u64::MAX };
        let wave = s.wave(k);
        for (j, o) in out.iter_mut().enumerate() {
            let ks = s.knots.get(j).map_or(&[][..], Vec::as_slice);
            let n = &mut self.next[j];
            while *n < ks.len() && ks[*n].step <= k {
                *n += 1;
            }
            *o = s.value(j, self.base[j], ks, *n, k, wave);
            if let Some(next) = ks.get(*n) {
                // A ramp moves every step; a jump holds until its knot.
                holds_until = holds_until.min(if next.ramp && *n > 0 { k + 1 } else { next.step });
            }
        }
        self.holds_until = holds_until;
        true
    }
}

#[cfg(test)]
mod tests;
