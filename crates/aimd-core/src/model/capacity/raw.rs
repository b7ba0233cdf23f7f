//! The `capacity` key as written, in a scenario file (`[capacity]` for every run, or a
//! run's own `capacity = {...}`) and in Python (`capacity={...}`): changes, ramps, a
//! periodic profile or a trace file, checked with their key paths and compiled into knots.

use super::{CapacitySchedule, Knot, Periodic, trace};
use crate::error::{AimdError, Result};
use crate::model::resource::Resource;
use serde::Deserialize;
use std::path::Path;

/// One number for every resource, or one per resource.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum PerResource {
    One(f64),
    Each(Vec<f64>),
}

impl PerResource {
    /// The values for `m` resources; `key` names the list in errors.
    fn values(&self, m: usize, key: &str) -> Result<Vec<f64>> {
        match self {
            Self::One(v) => Ok(vec![*v; m]),
            Self::Each(v) if v.len() == m => Ok(v.clone()),
            Self::Each(v) => Err(AimdError::input(
                key,
                format!(
                    "{} values given, expected one per resource ({m}) or one for all",
                    v.len()
                ),
            )),
        }
    }
}

/// A capacity as written: `value` (absolute) or `scale` (times the scenario's `C_j`).
fn capacities(value: &Option<PerResource>, scale: &Option<PerResource>, base: &[f64], key: &str) -> Result<Vec<f64>> {
    let m = base.len();
    let (v, what) = match (value, scale) {
        (Some(v), None) => (v.values(m, &format!("{key}.value"))?, "value"),
        (None, Some(s)) => (s.values(m, &format!("{key}.scale"))?, "scale"),
        _ => {
            return Err(AimdError::input(
                key,
                "give exactly one of `value` (the capacities) or `scale` (times each resource's capacity)",
            ));
        }
    };
    v.iter()
        .zip(base)
        .enumerate()
        .map(|(j, (&x, &c))| {
            let c = if what == "scale" { x * c } else { x };
            if x.is_finite() && x > 0.0 && c.is_finite() {
                Ok(c)
            } else {
                Err(AimdError::parameter(
                    format!("{key}.{what}[{j}]"),
                    x,
                    "a finite number > 0",
                ))
            }
        })
        .collect()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawChange {
    step: u64,
    value: Option<PerResource>,
    scale: Option<PerResource>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRamp {
    from: u64,
    to: u64,
    value: Option<PerResource>,
    scale: Option<PerResource>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPeriodic {
    period: u64,
    amplitude: PerResource,
    #[serde(default)]
    phase: u64,
}

/// The `capacity` key as written:
///
/// ```toml
/// [capacity]
/// band = 0.05                                    # optional: the settling band
/// change = [{ step = 15000, scale = 0.7 }]       # jumps: `value = [..]` or `scale = x | [..]`
/// ramp = [{ from = 20000, to = 22000, scale = 1 }]   # linear moves to a capacity
/// periodic = { period = 10000, amplitude = 0.2, phase = 0 }
/// # trace = "capacity.csv"                       # or a file: step,<resource>,...
/// ```
///
/// The Python bindings read their `capacity={...}` dicts into this same type.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCapacity {
    #[serde(default)]
    change: Vec<RawChange>,
    #[serde(default)]
    ramp: Vec<RawRamp>,
    periodic: Option<RawPeriodic>,
    trace: Option<String>,
    band: Option<f64>,
}

/// A change or a ramp, in the order they take effect.
struct Move {
    start: u64,
    end: u64,
    values: Vec<f64>,
    ramp: bool,
    key: String,
}

impl RawCapacity {
    /// The schedule over `resources`, for a run of `steps` steps (a change after it is an
    /// error: `u64::MAX` for a run without a last step); a relative trace path is looked up
    /// in `base_dir`. Errors name their keys under `capacity.`.
    pub fn schedule(&self, resources: &[Resource], steps: u64, base_dir: &Path) -> Result<CapacitySchedule> {
        let base: Vec<f64> = resources.iter().map(|r| r.capacity).collect();
        let m = base.len();
        let knots = match &self.trace {
            Some(path) => {
                if !(self.change.is_empty() && self.ramp.is_empty()) {
                    return Err(AimdError::input(
                        "capacity.trace",
                        "given with `change` or `ramp`: a trace sets every capacity; give one or the other",
                    ));
                }
                if path.trim().is_empty() {
                    return Err(AimdError::parameter(
                        "capacity.trace",
                        "\"\"",
                        "the path of a CSV file with columns step,<resource>,...",
                    ));
                }
                trace::read(&base_dir.join(path), resources, steps)?
            }
            None => self.moves(&base, steps)?,
        };
        let periodic = match &self.periodic {
            None => None,
            Some(p) => Some(Periodic {
                period: p.period,
                amplitude: p.amplitude.values(m, "capacity.periodic.amplitude")?,
                phase: p.phase,
            }),
        };
        // Capacities that never leave the scenario's are the constant schedule: the run and
        // every output are then exactly those of a run without one.
        let flat = knots
            .iter()
            .zip(&base)
            .all(|(ks, &c)| ks.iter().all(|k| k.value.to_bits() == c.to_bits()));
        let still = periodic.as_ref().is_none_or(|p| p.amplitude.iter().all(|&a| a == 0.0));
        let mut s = CapacitySchedule::from_knots(knots, periodic)?;
        if let Some(b) = self.band {
            s = s.with_band(b)?;
        }
        s.validate(m)?;
        Ok(if flat && still { CapacitySchedule::default() } else { s })
    }

    /// The changes and ramps as knots: checked in the order they take effect, none inside
    /// another, none after the run.
    fn moves(&self, base: &[f64], steps: u64) -> Result<Vec<Vec<Knot>>> {
        let mut moves = Vec::with_capacity(self.change.len() + self.ramp.len());
        for (i, c) in self.change.iter().enumerate() {
            let key = format!("capacity.change[{i}]");
            moves.push(Move {
                start: c.step,
                end: c.step,
                values: capacities(&c.value, &c.scale, base, &key)?,
                ramp: false,
                key,
            });
        }
        for (i, r) in self.ramp.iter().enumerate() {
            let key = format!("capacity.ramp[{i}]");
            if r.to <= r.from {
                return Err(AimdError::parameter(
                    format!("{key}.to"),
                    r.to,
                    format!("a step after `from` = {}", r.from),
                ));
            }
            moves.push(Move {
                start: r.from,
                end: r.to,
                values: capacities(&r.value, &r.scale, base, &key)?,
                ramp: true,
                key,
            });
        }
        moves.sort_by_key(|mv| (mv.start, mv.end));
        let mut knots = vec![Vec::<Knot>::new(); base.len()];
        let mut held = base.to_vec();
        let mut last: Option<&Move> = None;
        for mv in &moves {
            let at = if mv.ramp { "from" } else { "step" };
            if mv.end > steps {
                return Err(AimdError::parameter(
                    format!("{}.{}", mv.key, if mv.ramp { "to" } else { "step" }),
                    mv.end,
                    format!("a step in 0..={steps}, the run's steps"),
                ));
            }
            if let Some(p) = last {
                // A ramp may start where the move before it ended; a jump may not land on it.
                let clash = mv.start < p.end || (mv.start == p.end && !mv.ramp);
                if clash {
                    return Err(AimdError::input(
                        format!("{}.{at}", mv.key),
                        format!(
                            "{} falls on {} (steps {}..={}): moves of the capacity may not overlap",
                            mv.start, p.key, p.start, p.end
                        ),
                    ));
                }
            }
            for (j, ks) in knots.iter_mut().enumerate() {
                if mv.ramp && ks.last().map(|k| k.step) != Some(mv.start) {
                    ks.push(Knot {
                        step: mv.start,
                        value: held[j],
                        ramp: false,
                    });
                }
                ks.push(Knot {
                    step: mv.end,
                    value: mv.values[j],
                    ramp: mv.ramp,
                });
                held[j] = mv.values[j];
            }
            last = Some(mv);
        }
        Ok(knots)
    }
}
