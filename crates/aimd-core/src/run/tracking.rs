//! How the averages follow moving capacities: for every change of the capacities, the
//! steps until the averages are back within the band of the optimum in force, and how
//! much and how long their total overshoots the capacity in force. Computed from the records
//! alone, after the run, so it costs the run nothing and every front end reports the same.
//!
//! Resolution is the record interval: a change settles at a recorded step, and the
//! overshoot is the largest seen at one.

use crate::model::capacity::{CapacitySchedule, Change};
use crate::run::metrics::Record;
use serde::{Deserialize, Serialize};

/// How the run followed one change of the capacities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settling {
    /// First step at which the capacities moved.
    pub start: u64,
    /// The step from which the new capacities hold (`start` for a jump).
    pub end: u64,
    /// Steps from `end` to the first record from which every resource's relative distance
    /// of the averages to `x*(k)` (`Distance::mean_rel`) stays within the band at every
    /// record until the next change (or the run's end); `None` when it never does, or the
    /// run had no optimum.
    pub settle_steps: Option<u64>,
    /// Per resource, the largest `sum_i xbar_ij(k) / C_j(k) - 1` (0 when never above) at
    /// the records from `start` to the next change: how far the averages' total overshoots
    /// the capacity in force. After a drop it is at least what the drop itself makes of the
    /// old allocation (`C_old / C_new - 1` for averages that were at capacity);
    /// `overshoot_steps` says how long it lasts.
    pub overshoot: Vec<f64>,
    /// Per resource, the steps from `end` to the first record from which the averages'
    /// total stays at most `(1 + band) C_j(k)` until the next change (0: never above it;
    /// `None`: still above at the last record).
    pub overshoot_steps: Vec<Option<u64>>,
}

/// The tracking measures of a run whose capacities move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tracking {
    /// The band a change settles into.
    pub band: f64,
    /// One entry per change of the capacities the run reached, in order (none for a
    /// periodic profile alone: it never holds still).
    pub changes: Vec<Settling>,
    /// The mean over the records of the largest relative distance to `x*(k)` across
    /// resources (`None` without an optimum).
    pub mean_distance: Option<f64>,
}

/// The tracking measures of `records`, taken under `schedule` over the scenario's
/// capacities `base`; `None` when the capacities do not move.
pub fn tracking(records: &[Record], schedule: &CapacitySchedule, base: &[f64]) -> Option<Tracking> {
    if schedule.is_constant() {
        return None;
    }
    let band = schedule.band();
    // Changes the run did not reach (a run cut short: `--steps`, an interruption) are none.
    let reached = records.last().map_or(0, |r| r.step);
    let changes: Vec<Change> = schedule
        .changes(base)
        .into_iter()
        .filter(|c| c.start <= reached)
        .collect();
    let worst = |r: &Record| {
        r.distance
            .as_ref()
            .map(|d| d.mean_rel.iter().fold(0.0_f64, |a, &b| a.max(b)))
    };
    let settlings = changes
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let until = changes.get(i + 1).map_or(u64::MAX, |n| n.start);
            let within: Vec<&Record> = records.iter().filter(|r| r.step >= c.start && r.step < until).collect();
            settle(c, &within, band, &worst)
        })
        .collect();
    let distances: Vec<f64> = records.iter().filter_map(worst).filter(|d| d.is_finite()).collect();
    let mean_distance = (!distances.is_empty()).then(|| distances.iter().sum::<f64>() / distances.len() as f64);
    Some(Tracking {
        band,
        changes: settlings,
        mean_distance,
    })
}

fn settle(c: &Change, records: &[&Record], band: f64, worst: &dyn Fn(&Record) -> Option<f64>) -> Settling {
    let m = records.first().map_or(0, |r| r.capacity.len());
    let ratio = |r: &Record, j: usize| r.sum_average[j] / r.capacity[j];
    let mut overshoot = vec![0.0_f64; m];
    for r in records {
        for (j, o) in overshoot.iter_mut().enumerate() {
            *o = o.max(ratio(r, j) - 1.0);
        }
    }
    let after: Vec<&Record> = records.iter().copied().filter(|r| r.step >= c.end).collect();
    let settled = first_for_good(&after, |r| worst(r).is_some_and(|d| d <= band));
    let overshoot_steps = (0..m)
        .map(|j| first_for_good(&after, |r| ratio(r, j) <= 1.0 + band).map(|s| s - c.end))
        .collect();
    Settling {
        start: c.start,
        end: c.end,
        settle_steps: settled.map(|s| s - c.end),
        overshoot,
        overshoot_steps,
    }
}

/// The step of the first record from which `ok` holds at every later one (`None`: it does
/// not hold at the last).
fn first_for_good(records: &[&Record], ok: impl Fn(&Record) -> bool) -> Option<u64> {
    let mut from = None;
    for r in records.iter().rev() {
        if !ok(r) {
            break;
        }
        from = Some(r.step);
    }
    from
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::capacity::Knot;

    fn rec(step: u64, dist: f64, sum_average: f64) -> Record {
        Record {
            step,
            total_demand: vec![sum_average],
            events: vec![0],
            sum_average: vec![sum_average],
            gradient: Vec::new(),
            lambda_clamped: vec![0],
            threshold: vec![1.0],
            cost_average: 0.0,
            cost_demand: 0.0,
            distance: Some(crate::Distance {
                mean_rel: vec![dist],
                max_abs: vec![0.0],
                cost_ratio: 1.0,
            }),
            capacity: vec![if step >= 10 { 7.0 } else { 10.0 }],
        }
    }

    #[test]
    fn a_change_settles_at_the_first_record_that_stays_within_the_band() {
        let s = CapacitySchedule::from_knots(
            vec![vec![Knot {
                step: 10,
                value: 7.0,
                ramp: false,
            }]],
            None,
        )
        .unwrap();
        // Within the band at 20, out again at 30, back for good from 40.
        let records: Vec<Record> = [
            (0, 0.01, 10.0),
            (10, 0.3, 9.8),
            (20, 0.04, 7.7),
            (30, 0.06, 7.1),
            (40, 0.02, 7.0),
            (50, 0.01, 7.0),
        ]
        .iter()
        .map(|&(k, d, a)| rec(k, d, a))
        .collect();
        let t = tracking(&records, &s, &[10.0]).unwrap();
        assert_eq!(t.changes.len(), 1);
        let c = &t.changes[0];
        assert_eq!((c.start, c.end, c.settle_steps), (10, 10, Some(30)));
        assert!((c.overshoot[0] - 0.4).abs() < 1e-12, "{:?}", c.overshoot); // 9.8 / 7 - 1
        // Above 7 * 1.05 at 10 and 20 (7.7), within from 30 (7.1) on.
        assert_eq!(c.overshoot_steps, vec![Some(20)]);
        // Never back within the band: no settling step.
        let mut late = records.clone();
        late.last_mut().unwrap().distance.as_mut().unwrap().mean_rel[0] = 0.2;
        assert_eq!(tracking(&late, &s, &[10.0]).unwrap().changes[0].settle_steps, None);
        // A run that ends before a change does not report it.
        assert!(tracking(&records[..2], &s, &[10.0]).unwrap().changes.len() == 1);
        assert!(tracking(&records[..1], &s, &[10.0]).unwrap().changes.is_empty());
        // A constant schedule has no tracking at all.
        assert!(tracking(&records, &CapacitySchedule::default(), &[10.0]).is_none());
    }
}
