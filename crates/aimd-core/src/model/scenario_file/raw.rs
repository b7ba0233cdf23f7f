//! The scenario file as TOML gives it: resources, agents, sweeps and the optimum setting,
//! before the runs are resolved against the defaults.

use super::AgentSource;
use super::runs::{RawRun, rename};
use crate::cost::{read_terms_csv, read_terms_csv_over, read_terms_csv_span, read_terms_csv_span_over};
use crate::error::{AimdError, Result};
use crate::model::capacity::RawCapacity;
use crate::model::resource::Resource;
use crate::model::scenario::Agents;
use crate::model::sweep::{MAX_RUNS, SweepSpec, SweepValue};
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFile {
    pub(super) resources: Vec<RawResource>,
    pub(super) agents: RawAgents,
    #[serde(default)]
    pub(super) defaults: RawRun,
    #[serde(default)]
    pub(super) runs: Vec<RawRun>,
    pub(super) sweep: Option<RawSweep>,
    /// `[capacity]`: the capacities over time of every run that sets none of its own.
    pub(super) capacity: Option<RawCapacity>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSweep {
    pub(super) grid: Option<Ordered<Vec<SweepValue>>>,
    pub(super) points: Option<Vec<Ordered<SweepValue>>>,
    pub(super) seeds: Option<RawSeeds>,
}

/// `seeds = 1000` (seeds 0 to 999) or `seeds = [1, 2, 3]`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum RawSeeds {
    Count(u64),
    List(Vec<u64>),
}

/// A TOML table's entries in file order (toml's `preserve_order` keeps it): the grid's order is the
/// order of the runs.
#[derive(Debug)]
pub(super) struct Ordered<V>(Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Ordered<V> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for Visit<V> {
            type Value = Ordered<V>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a table of settings")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> std::result::Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, V>()? {
                    out.push((k, v));
                }
                Ok(Ordered(out))
            }
        }
        d.deserialize_map(Visit(std::marker::PhantomData))
    }
}

impl RawSweep {
    pub(super) fn into_spec(self) -> Result<SweepSpec> {
        // A count is checked before its seeds are made: `seeds = 1000000000000` is a message,
        // not an allocation of 8 TB.
        if let Some(RawSeeds::Count(n)) = &self.seeds
            && *n > MAX_RUNS as u64
        {
            return Err(AimdError::parameter(
                "sweep.seeds",
                n,
                format!("a count of at most {MAX_RUNS} (a sweep has at most {MAX_RUNS} runs)"),
            ));
        }
        let seeds = self.seeds.map(|s| match s {
            RawSeeds::Count(n) => (0..n).collect(),
            RawSeeds::List(v) => v,
        });
        if seeds.as_ref().is_some_and(Vec::is_empty) {
            return Err(AimdError::parameter("sweep.seeds", "0 seeds", "at least one seed"));
        }
        match (self.grid, self.points) {
            (Some(_), Some(_)) => Err(AimdError::input("sweep", "give either `grid` or `points`, not both")),
            (None, Some(points)) => {
                let columns: Vec<String> = points
                    .first()
                    .map_or(Vec::new(), |p| p.0.iter().map(|(k, _)| k.clone()).collect());
                let mut rows = Vec::with_capacity(points.len());
                for (p, point) in points.into_iter().enumerate() {
                    let mut row = Vec::with_capacity(columns.len());
                    for c in &columns {
                        let v = point.0.iter().find(|(k, _)| k == c).map(|(_, v)| v.clone());
                        row.push(v.ok_or_else(|| {
                            AimdError::input(
                                format!("sweep.points[{p}]"),
                                format!(
                                    "sets no {c}: every point sets the same settings as the first ({})",
                                    columns.join(", ")
                                ),
                            )
                        })?);
                    }
                    if let Some((k, _)) = point.0.iter().find(|(k, _)| !columns.contains(k)) {
                        return Err(AimdError::input(
                            format!("sweep.points[{p}]"),
                            format!(
                                "sets {k}, which the first point does not ({}): every point sets the same settings",
                                columns.join(", ")
                            ),
                        ));
                    }
                    rows.push(row);
                }
                Ok(SweepSpec {
                    columns,
                    values: rows,
                    is_points: true,
                    seeds,
                })
            }
            (grid, None) => {
                let grid = grid.map_or(Vec::new(), |g| g.0);
                if grid.is_empty() && seeds.is_none() {
                    return Err(AimdError::input(
                        "sweep",
                        "give `grid`, `points` or `seeds`: nothing to sweep",
                    ));
                }
                let (columns, values) = grid.into_iter().unzip();
                Ok(SweepSpec {
                    columns,
                    values,
                    is_points: false,
                    seeds,
                })
            }
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawResource {
    pub(super) name: String,
    pub(super) capacity: f64,
    pub(super) alpha: f64,
    pub(super) beta: f64,
    #[serde(alias = "Gamma")]
    pub(super) gamma_norm: f64,
    #[serde(default = "one")]
    pub(super) threshold: f64,
}

pub(super) fn one() -> f64 {
    1.0
}

impl RawResource {
    /// Unvalidated: [`Scenario::new`] checks every field under `resources[j]`.
    pub(super) fn into_resource(self) -> Resource {
        Resource {
            name: self.name,
            capacity: self.capacity,
            alpha: self.alpha,
            beta: self.beta,
            gamma_norm: self.gamma_norm,
            threshold: self.threshold,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAgents {
    pub(super) tourist: Option<RawTourist>,
    pub(super) csv: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTourist {
    pub(super) count: usize,
    #[serde(default)]
    pub(super) seed: u64,
}

impl RawAgents {
    /// The agents of a file with `resources` `[[resources]]` tables (a terms CSV's resource
    /// indices are checked against them, naming the line; none: the scenario says so).
    pub(super) fn load(
        &self,
        base_dir: &Path,
        span: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
        resources: usize,
    ) -> Result<(Agents, AgentSource)> {
        match (&self.tourist, &self.csv) {
            (Some(t), None) => {
                let agents = match span {
                    None => Agents::tourist(t.count, t.seed),
                    // A count of 0 is refused by the draw, before any span is asked for.
                    Some(w) if t.count > 0 => Agents::tourist_span(t.count, t.seed, w(t.count)),
                    Some(_) => Agents::tourist(t.count, t.seed),
                };
                let agents = agents.map_err(|e| {
                    rename(e, |name| match name {
                        "agents.count" => "agents.tourist.count".into(),
                        other => format!("agents.tourist.{other}"),
                    })
                })?;
                Ok((
                    agents,
                    AgentSource::Tourist {
                        count: t.count,
                        seed: t.seed,
                    },
                ))
            }
            (None, Some(csv)) => {
                if csv.trim().is_empty() {
                    return Err(AimdError::parameter(
                        "agents.csv",
                        "\"\"",
                        "the path of a terms CSV file",
                    ));
                }
                let path = base_dir.join(csv);
                let costs = match (span, resources) {
                    (None, 0) => read_terms_csv(&path)?,
                    (None, m) => read_terms_csv_over(&path, m)?,
                    // Streamed: a rank holds its span's terms only, never the whole file.
                    (Some(w), 0) => read_terms_csv_span(&path, w)?,
                    (Some(w), m) => read_terms_csv_span_over(&path, w, m)?,
                };
                Ok((Agents::separable(costs), AgentSource::Csv(path)))
            }
            _ => Err(AimdError::input(
                "agents",
                "give exactly one of `tourist = { count = N, seed = S }` or `csv = \"file.csv\"`",
            )),
        }
    }
}
