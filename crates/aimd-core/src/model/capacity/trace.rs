//! A capacity trace file: a header `step,<resource>,...` naming the scenario's resources in
//! order, then one row per change, steps strictly increasing, each value the resource's
//! capacity from that step on. Read under the input bounds (line length, file size, rows),
//! every error naming the file, the line and the column.

use super::{Knot, MAX_CAPACITY_KNOTS};
use crate::error::{AimdError, Result};
use crate::limits::bounded::{self, Bounded, Exceeded, MAX_CSV_LINE, max_scenario_bytes};
use crate::model::resource::Resource;
use std::path::Path;

/// The knots of each resource from the trace at `path`, for a run of `steps` steps. Rows
/// that repeat every value of the row before them add no knot.
pub(super) fn read(path: &Path, resources: &[Resource], steps: u64) -> Result<Vec<Vec<Knot>>> {
    let m = resources.len();
    let file = std::fs::File::open(path).map_err(|source| AimdError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(Bounded::new(
            std::io::BufReader::new(file),
            max_scenario_bytes(),
            MAX_CSV_LINE,
        ));
    check_header(path, &mut reader, resources)?;
    let mut knots = vec![Vec::<Knot>::new(); m];
    let mut last: Option<(u64, Vec<f64>)> = None;
    let mut held = 0usize;
    let mut rec = csv::StringRecord::new();
    while reader.read_record(&mut rec).map_err(|e| csv_error(path, e, 0))? {
        let line = rec.position().map_or(0, |p| p.line());
        let (step, values) = row(path, line, &rec, resources, steps, last.as_ref().map(|l| l.0))?;
        if last.as_ref().is_none_or(|(_, prev)| *prev != values) {
            held += m;
            if held > MAX_CAPACITY_KNOTS {
                return Err(AimdError::parse(
                    path,
                    line,
                    format!(
                        "too long: more than {} rows of changes for {m} resources",
                        MAX_CAPACITY_KNOTS / m
                    ),
                ));
            }
            for (ks, &value) in knots.iter_mut().zip(&values) {
                ks.push(Knot {
                    step,
                    value,
                    ramp: false,
                });
            }
        }
        last = Some((step, values));
    }
    if last.is_none() {
        return Err(AimdError::parse(
            path,
            1,
            "no rows: the file has a header but no capacities",
        ));
    }
    Ok(knots)
}

/// The header must be `step` and the resources' names in order.
fn check_header<R: std::io::Read>(path: &Path, reader: &mut csv::Reader<R>, resources: &[Resource]) -> Result<()> {
    let header = reader.headers().map_err(|e| csv_error(path, e, 1))?.clone();
    let want: Vec<&str> = std::iter::once("step")
        .chain(resources.iter().map(|r| r.name.as_str()))
        .collect();
    let got: Vec<&str> = header.iter().collect();
    if got == want {
        return Ok(());
    }
    let at = want
        .iter()
        .zip(&got)
        .position(|(w, g)| w != g)
        .unwrap_or(want.len().min(got.len()));
    Err(AimdError::parse(
        path,
        1,
        format!(
            "column {}: header is {:?}, expected {:?} (step, then the scenario's resources in order)",
            at + 1,
            got.join(","),
            want.join(",")
        ),
    ))
}

/// One row: its step (after `prev`, at most `steps`) and a capacity per resource.
fn row(
    path: &Path,
    line: u64,
    rec: &csv::StringRecord,
    resources: &[Resource],
    steps: u64,
    prev: Option<u64>,
) -> Result<(u64, Vec<f64>)> {
    let m = resources.len();
    let bad = |message: String| AimdError::parse(path, line, message);
    if rec.len() != m + 1 {
        return Err(bad(format!(
            "{} fields, expected {} (step and one per resource)",
            rec.len(),
            m + 1
        )));
    }
    let step: u64 = rec[0].parse().map_err(|_| {
        bad(format!(
            "column 1 (step): {:?} is not a step (an integer >= 0)",
            cut(&rec[0])
        ))
    })?;
    if step > steps {
        return Err(bad(format!(
            "column 1 (step): {step} is after the run's last step {steps}"
        )));
    }
    if let Some(prev) = prev
        && step <= prev
    {
        return Err(bad(format!(
            "column 1 (step): {step} does not follow {prev}: steps must increase"
        )));
    }
    let mut values = Vec::with_capacity(m);
    for (j, r) in resources.iter().enumerate() {
        let field = &rec[j + 1];
        let v: f64 = field.parse().map_err(|_| {
            bad(format!(
                "column {} ({}): {:?} is not a number",
                j + 2,
                r.name,
                cut(field)
            ))
        })?;
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(format!(
                "column {} ({}): {v} is not a finite capacity > 0",
                j + 2,
                r.name
            )));
        }
        values.push(v);
    }
    Ok((step, values))
}

/// A field quoted in an error: at most 40 characters of it.
fn cut(s: &str) -> String {
    s.chars().take(40).collect()
}

fn csv_error(path: &Path, e: csv::Error, line: u64) -> AimdError {
    let pos = e.position().map_or(line, |p| p.line());
    if let csv::ErrorKind::Io(io) = e.kind() {
        match bounded::exceeded(io) {
            Some(Exceeded::Line { line, max }) => {
                return AimdError::parse(path, line, format!("the line is longer than {max} bytes"));
            }
            Some(Exceeded::Size(max)) => {
                return AimdError::parse(path, pos, format!("too long: the file is longer than {max} bytes"));
            }
            None => {}
        }
    }
    AimdError::parse(path, pos, e.to_string())
}
