//! The summary `run` prints: a table that fits an 80-column terminal (one line per run and
//! resource, so that it stays narrow however many resources there are), or with `--json`
//! one JSON document for scripts.

use crate::summary::fin;
use aimd_core::{NamedRun, RunResult};
use serde::Serialize;

/// Widths of the text columns: run, algorithm, steps, resource, events, rel. distance,
/// cost ratio, wall s. With the separating spaces they add up to 79.
const WIDTHS: [usize; 8] = [14, 7, 10, 8, 9, 9, 8, 7];

/// The widest line the table prints (the terminal's 80 columns, less one for the cursor).
#[cfg(test)]
const MAX_WIDTH: usize = 79;

/// The per-run summary, printed as each run finishes (text) or at the end (`--json`).
pub struct Table {
    json: bool,
    header_done: bool,
    rows: Vec<JsonRow>,
}

/// One run in the `--json` document.
#[derive(Serialize)]
pub struct JsonRow {
    run: String,
    algorithm: &'static str,
    steps: u64,
    requested_steps: u64,
    complete: bool,
    /// Per resource, in the scenario's order.
    resources: Vec<String>,
    events: Vec<u64>,
    mean_rel_distance: Option<Vec<Option<f64>>>,
    cost_ratio: Option<f64>,
    /// The certificate status of the optimum the distances are measured against
    /// (`optimal` or `inaccurate`), `null` without one.
    optimum_status: Option<&'static str>,
    wall_seconds: f64,
    /// The run's output directory.
    dir: String,
}

/// Most capacity changes the table lists per run (summary.json has all of them).
const MAX_CHANGES_SHOWN: usize = 4;

/// One line per change of the capacities (moving capacities only): when it settled within
/// the band of `x*(k)`.
fn tracking_lines(r: &RunResult) -> Vec<String> {
    let Some(t) = r.tracking.as_ref() else {
        return Vec::new();
    };
    let mut out: Vec<String> = t
        .changes
        .iter()
        .take(MAX_CHANGES_SHOWN)
        .map(|c| {
            let what = if c.start == c.end {
                format!("capacity change at {}", c.end)
            } else {
                format!("capacity ramp {}..{}", c.start, c.end)
            };
            let how = match (c.settle_steps, r.optimum.is_some()) {
                (Some(k), _) => format!("settled within {} of x* after {k} steps", t.band),
                (None, true) => format!("not settled within {} of x* by the end", t.band),
                (None, false) => "no optimum to settle to".to_string(),
            };
            format!("  {what}: {how}")
        })
        .collect();
    if t.changes.len() > MAX_CHANGES_SHOWN {
        out.push(format!(
            "  ... and {} more capacity changes (summary.json)",
            t.changes.len() - MAX_CHANGES_SHOWN
        ));
    }
    out
}

/// `D-AIMD`, `S-AIMD`, `classic`: the paper's names, short enough for the table.
fn short_name(algorithm: aimd_core::Algorithm) -> &'static str {
    match algorithm {
        aimd_core::Algorithm::Deterministic => "D-AIMD",
        aimd_core::Algorithm::Stochastic => "S-AIMD",
        aimd_core::Algorithm::Classic => "classic",
    }
}

/// `s` cut to `w` characters, the last replaced by `~` when cut.
fn fit(s: &str, w: usize) -> String {
    if s.chars().count() <= w {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(w.saturating_sub(1)).collect();
        t.push('~');
        t
    }
}

/// Wall seconds in at most 7 characters (up to about 115 days).
fn seconds_text(s: f64) -> String {
    if s < 100.0 {
        format!("{s:.2}")
    } else if s < 10_000.0 {
        format!("{s:.1}")
    } else {
        format!("{s:.0}")
    }
}

/// Lays out one line: text cells left-aligned, numbers right-aligned.
fn layout(cells: &[String; 8]) -> String {
    let mut line = String::new();
    for (c, (cell, &w)) in cells.iter().zip(&WIDTHS).enumerate() {
        if c > 0 {
            line.push(' ');
        }
        if c < 2 || c == 3 {
            line.push_str(&format!("{cell:<w$}"));
        } else {
            line.push_str(&format!("{cell:>w$}"));
        }
    }
    line.trim_end().to_string()
}

impl Table {
    /// A text table, or a JSON document when `json`.
    pub fn new(json: bool) -> Self {
        Self {
            json,
            header_done: false,
            rows: Vec::new(),
        }
    }

    /// The lines of one run's rows (the header first, the first time).
    pub fn lines(&mut self, run: &NamedRun, r: &RunResult, total_seconds: f64) -> Vec<String> {
        let mut out = Vec::new();
        if !self.header_done {
            self.header_done = true;
            let header = [
                "run", "alg.", "steps", "resource", "events", "rel.dist", "cost/opt", "wall s",
            ]
            .map(String::from);
            out.push(layout(&header));
        }
        let distance = r.last_record().and_then(|l| l.distance.as_ref());
        let steps = if r.complete {
            r.steps.to_string()
        } else {
            format!("{}*", r.steps)
        };
        // A name longer than its column gets a line of its own.
        let long_name = run.name.chars().count() > WIDTHS[0];
        if long_name {
            out.push(run.name.clone());
        }
        for (j, resource) in r.resources.iter().enumerate() {
            let first = j == 0;
            let keep = |s: String| if first { s } else { String::new() };
            let cells = [
                keep(if long_name { String::new() } else { run.name.clone() }),
                keep(short_name(r.algorithm).into()),
                keep(steps.clone()),
                fit(resource, WIDTHS[3]),
                r.events[j].to_string(),
                distance.map_or("-".into(), |d| format!("{:.2e}", d.mean_rel[j])),
                keep(distance.map_or("-".into(), |d| format!("{:.6}", d.cost_ratio))),
                keep(seconds_text(total_seconds)),
            ];
            out.push(layout(&cells));
        }
        out.extend(tracking_lines(r));
        // Distances measured against an x* that failed the strict certificate are marked,
        // so they are never read as exact.
        if let Some(o) = r.optimum.as_ref().filter(|o| !o.success()) {
            out.push(format!(
                "  ! x* is {} (KKT residual {:.1e}): distances only that exact",
                o.status.name(),
                o.kkt.max_violation()
            ));
        }
        out
    }

    /// Adds a finished run: printed now (text) or kept for [`Table::finish`] (`--json`).
    pub fn row(&mut self, run: &NamedRun, r: &RunResult, total_seconds: f64, dir: &std::path::Path) {
        if self.json {
            let distance = r.last_record().and_then(|l| l.distance.as_ref());
            self.rows.push(JsonRow {
                run: run.name.clone(),
                algorithm: r.algorithm.name(),
                steps: r.steps,
                requested_steps: r.requested_steps,
                complete: r.complete,
                resources: r.resources.clone(),
                events: r.events.clone(),
                mean_rel_distance: distance.map(|d| d.mean_rel.iter().map(|&x| fin(x)).collect()),
                cost_ratio: distance.and_then(|d| fin(d.cost_ratio)),
                optimum_status: r.optimum.as_ref().map(|o| o.status.name()),
                wall_seconds: total_seconds,
                dir: dir.display().to_string(),
            });
        } else {
            for line in self.lines(run, r, total_seconds) {
                println!("{line}");
            }
        }
    }

    /// Prints the JSON document (`{"runs": [...]}`), when `--json`.
    pub fn finish(&self) {
        if self.json {
            #[derive(Serialize)]
            struct Doc<'a> {
                runs: &'a [JsonRow],
            }
            if let Ok(text) = serde_json::to_string_pretty(&Doc { runs: &self.rows }) {
                println!("{text}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aimd_core::{Algorithm, RunConfig, Scenario, simulate};
    use std::sync::Arc;

    #[test]
    fn widths_add_up_to_the_limit() {
        assert_eq!(WIDTHS.iter().sum::<usize>() + WIDTHS.len() - 1, MAX_WIDTH);
    }

    #[test]
    fn every_line_fits_80_columns_with_long_names_and_big_numbers() {
        let s = Arc::new(Scenario::paper(1).unwrap());
        let mut c = RunConfig::new(Algorithm::Stochastic, 300);
        c.record_every = 300;
        let mut r = simulate(&s, &c).unwrap();
        r.events = vec![123_456_789; 3];
        r.resources[1] = "a-very-long-resource-name".into();
        let mut t = Table::new(false);
        let mut lines = Vec::new();
        for name in ["s-aimd", "a-run-name-that-is-far-too-long-for-its-column"] {
            let run = aimd_core::NamedRun {
                name: name.into(),
                config: c.clone(),
            };
            lines.extend(t.lines(&run, &r, 12345.678));
        }
        assert_eq!(lines.len(), 1 + 3 + 1 + 3, "{lines:#?}");
        for l in &lines {
            assert!(l.chars().count() <= MAX_WIDTH, "{} columns: {l}", l.chars().count());
        }
        assert!(lines[1].starts_with("s-aimd         S-AIMD"), "{}", lines[1]);
        assert!(lines[2].contains("a-very-~"), "{}", lines[2]);
        assert_eq!(lines[4], "a-run-name-that-is-far-too-long-for-its-column");
    }

    #[test]
    fn moving_capacities_get_a_line_per_change_within_80_columns() {
        let s = Arc::new(Scenario::paper(1).unwrap());
        let mut c = RunConfig::new(Algorithm::Deterministic, 2_000);
        c.record_every = 10;
        c.averaging = aimd_core::Averaging::Exponential { weight: 0.05 };
        let raw: aimd_core::RawCapacity =
            toml::from_str("change = [{ step = 500, scale = 0.7 }, { step = 1990, scale = 0.5 }]\nband = 0.2").unwrap();
        c.capacity = Arc::new(raw.schedule(s.resources(), 2_000, std::path::Path::new(".")).unwrap());
        let r = simulate(&s, &c).unwrap();
        let run = aimd_core::NamedRun {
            name: "d".into(),
            config: c,
        };
        let lines = Table::new(false).lines(&run, &r, 1.0);
        let settle = r.tracking.as_ref().unwrap().changes[0].settle_steps.unwrap();
        assert_eq!(
            lines[4],
            format!("  capacity change at 500: settled within 0.2 of x* after {settle} steps")
        );
        assert_eq!(
            lines[5],
            "  capacity change at 1990: not settled within 0.2 of x* by the end"
        );
        assert!(lines.iter().all(|l| l.chars().count() <= MAX_WIDTH), "{lines:#?}");
        // A run whose capacities hold prints no such line.
        let plain = simulate(&s, &RunConfig::new(Algorithm::Deterministic, 200)).unwrap();
        assert!(
            !Table::new(false)
                .lines(&run, &plain, 1.0)
                .iter()
                .any(|l| l.contains("capacity"))
        );
    }

    #[test]
    fn a_run_against_an_inaccurate_optimum_says_so() {
        let s = Arc::new(Scenario::paper(1).unwrap());
        let c = RunConfig::new(Algorithm::Deterministic, 20);
        let mut r = simulate(&s, &c).unwrap();
        let run = aimd_core::NamedRun {
            name: "d".into(),
            config: c,
        };
        assert!(!Table::new(false).lines(&run, &r, 1.0).iter().any(|l| l.contains("x*")));
        let mut o = (**r.optimum.as_ref().unwrap()).clone();
        o.status = aimd_core::OptimumStatus::Inaccurate;
        o.kkt.stationarity = 2.5e-5;
        r.optimum = Some(Arc::new(o));
        let lines = Table::new(false).lines(&run, &r, 1.0);
        let last = lines.last().unwrap();
        assert!(last.contains("x* is inaccurate (KKT residual 2.5e-5)"), "{lines:#?}");
        assert!(last.chars().count() <= MAX_WIDTH, "{last}");
    }
}
