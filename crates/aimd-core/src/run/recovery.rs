//! How long a run took to come back near the optimum after its population changed: an
//! analysis of its records or of the long timeseries.

use crate::error::{AimdError, Result};

/// Steps each change needed to come back within `threshold` of the optimum: for every step
/// in `changes`, the first recorded step at or after it whose largest mean relative
/// distance (over resources) is at most `threshold`, minus the change step; `None` if it
/// never did (or the run had no optimum).
///
/// ```
/// # use aimd_core::{recovery_steps, simulate, Algorithm, PopulationSchedule, RunConfig, Scenario};
/// # use std::sync::Arc;
/// let s = Arc::new(Scenario::paper(1)?);
/// let mut c = RunConfig::new(Algorithm::Deterministic, 4_000);
/// c.record_every = 10;
/// c.population = PopulationSchedule::default().leave_at(2_000, [3, 17, 42]);
/// let r = simulate(&s, &c)?;
/// let back = recovery_steps(&r.records, &[2_000], 0.05);
/// assert!(back[0].is_some_and(|k| k % 10 == 0));
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn recovery_steps(records: &[crate::Record], changes: &[u64], threshold: f64) -> Vec<Option<u64>> {
    let within = |r: &crate::Record| {
        r.distance
            .as_ref()
            .is_some_and(|d| d.mean_rel.iter().all(|&x| x <= threshold))
    };
    first_within(records.iter().map(|r| (r.step, within(r))), changes)
}

/// [`recovery_steps`] over the long timeseries (one row per recorded step and resource, as
/// [`crate::Timeseries`] and the Python `timeseries` hold it): its `step` and
/// `mean_rel_distance` columns, NaN where a step had no distance.
pub fn recovery_steps_long(
    step: &[u64],
    mean_rel_distance: &[f64],
    changes: &[u64],
    threshold: f64,
) -> Result<Vec<Option<u64>>> {
    if step.len() != mean_rel_distance.len() {
        return Err(AimdError::input(
            "recovery_steps",
            format!(
                "step has {} rows but mean_rel_distance has {}: expected columns of one table",
                step.len(),
                mean_rel_distance.len()
            ),
        ));
    }
    let rows = step.chunk_by(|a, b| a == b).scan(0, |at, group| {
        let rel = &mean_rel_distance[*at..*at + group.len()];
        *at += group.len();
        Some((group[0], rel.iter().all(|&x| x <= threshold)))
    });
    Ok(first_within(rows, changes))
}

/// For every change, the first `(step, within)` point at or after it that is within, as
/// steps after the change.
fn first_within(points: impl Iterator<Item = (u64, bool)> + Clone, changes: &[u64]) -> Vec<Option<u64>> {
    changes
        .iter()
        .map(|&s| {
            points
                .clone()
                .find(|&(step, within)| step >= s && within)
                .map(|(step, _)| step - s)
        })
        .collect()
}
