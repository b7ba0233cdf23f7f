//! The CSV tables of a run and of a sweep, numbers in shortest round-trip form (written
//! whole by [`crate::staged`]), and the parts of a run's final state they are written from.

use aimd_core::{Optimum, RunResult, Scenario, SeriesValues, SweepColumn, SweepTable, Timeseries, Trace};
use std::borrow::Cow;
use std::fmt::Write as _;
use std::io::{self, Write};

/// Formats a number so that it reads back to the same `f64`: the shortest digits that
/// round-trip (Rust's `Display`/`LowerExp`), in exponent form for very small or very large
/// magnitudes. Non-finite values become an empty cell, never `NaN` or `inf`.
pub fn num(out: &mut String, v: f64) {
    if !v.is_finite() {
        return;
    }
    let a = v.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

/// A CSV row built field by field into one reused buffer.
struct Row<W: Write> {
    csv: csv::Writer<W>,
    cell: String,
}

impl<W: Write> Row<W> {
    fn new(w: W, header: &[&str]) -> io::Result<Self> {
        let mut csv = csv::WriterBuilder::new().buffer_capacity(1 << 16).from_writer(w);
        csv.write_record(header)?;
        Ok(Self {
            csv,
            cell: String::with_capacity(32),
        })
    }

    fn f(&mut self, v: f64) -> io::Result<()> {
        self.cell.clear();
        num(&mut self.cell, v);
        self.csv.write_field(&self.cell)?;
        Ok(())
    }

    fn opt(&mut self, v: Option<f64>) -> io::Result<()> {
        match v {
            Some(v) => self.f(v),
            None => Ok(self.csv.write_field("")?),
        }
    }

    fn int(&mut self, v: u64) -> io::Result<()> {
        self.cell.clear();
        let _ = write!(self.cell, "{v}");
        self.csv.write_field(&self.cell)?;
        Ok(())
    }

    fn s(&mut self, v: &str) -> io::Result<()> {
        Ok(self.csv.write_field(v)?)
    }

    fn end(&mut self) -> io::Result<()> {
        Ok(self.csv.write_record(None::<&[u8]>)?)
    }

    fn finish(mut self) -> io::Result<()> {
        self.csv.flush()
    }
}

/// `timeseries.csv`: [`TIMESERIES_COLUMNS`](aimd_core::TIMESERIES_COLUMNS) (and the [`CAPACITY_COLUMNS`](aimd_core::CAPACITY_COLUMNS)
/// of moving capacities), one row per recorded step and resource.
pub fn write_timeseries(w: &mut dyn Write, result: &RunResult) -> io::Result<()> {
    let ts = Timeseries::from_records(&result.records);
    let names: Vec<&str> = ts.columns().iter().map(|c| c.name).collect();
    let mut row = Row::new(w, &names)?;
    for r in 0..ts.len() {
        timeseries_cells(&mut row, &ts, &result.resources, r)?;
        row.end()?;
    }
    row.finish()
}

/// The [`TIMESERIES_COLUMNS`](aimd_core::TIMESERIES_COLUMNS) cells of row `r`, written by each column's type.
fn timeseries_cells<W: Write>(row: &mut Row<W>, ts: &Timeseries, resources: &[String], r: usize) -> io::Result<()> {
    for col in ts.columns() {
        match col.values {
            SeriesValues::Count(v) => row.int(v[r])?,
            SeriesValues::Resource(v) => row.s(&resources[v[r]])?,
            SeriesValues::Real(v) => row.f(v[r])?,
            SeriesValues::MaybeReal(v) => row.opt(v.map(|v| v[r]))?,
        }
    }
    Ok(())
}

/// `sweep.csv`: `run`, the swept settings, then [`TIMESERIES_COLUMNS`](aimd_core::TIMESERIES_COLUMNS); one row per run,
/// recorded step and resource.
pub fn write_sweep(w: &mut dyn Write, t: &SweepTable, resources: &[String]) -> io::Result<()> {
    let mut header = vec!["run"];
    header.extend(t.columns.iter().map(|(n, _)| n.as_str()));
    header.extend(t.series.columns().iter().map(|c| c.name));
    let mut row = Row::new(w, &header)?;
    for r in 0..t.run.len() {
        row.int(t.run[r])?;
        for (_, col) in &t.columns {
            match col {
                SweepColumn::Int(v) => row.int(v[r])?,
                SweepColumn::Float(v) => row.f(v[r])?,
                SweepColumn::Text(v) => row.s(&v[r])?,
            }
        }
        timeseries_cells(&mut row, &t.series, resources, r)?;
        row.end()?;
    }
    row.finish()
}

/// Columns of `agents.csv`.
pub const AGENTS_COLUMNS: [&str; 6] = ["agent", "resource", "demand", "average", "gradient", "optimum"];

/// The final state of a contiguous range of agents, `rows` of them from agent `first`: each
/// array column-major over them (`rows x m`), as a run's result holds it for all its agents
/// and a shard's for its own. `agents.csv` is written from such parts in agent order, so
/// that a sharded job writes each rank's part as it arrives and never holds them all.
pub struct AgentPart<'a> {
    /// The first agent of the part.
    pub first: usize,
    /// Its number of agents.
    pub rows: usize,
    /// Final demands `x(K)`.
    pub demand: Cow<'a, [f64]>,
    /// Final averages.
    pub average: Cow<'a, [f64]>,
    /// Final derivatives.
    pub gradient: Cow<'a, [f64]>,
    /// `x*` of the part, when the run has an optimum.
    pub optimum: Option<Cow<'a, [f64]>>,
}

impl<'a> AgentPart<'a> {
    /// All agents of a run that is not sharded (or a shard's own, when `first` is its first
    /// agent and `x` its part of `x*`), borrowed.
    pub fn of(r: &'a RunResult, first: usize, x: Option<&'a [f64]>) -> Self {
        let m = r.resources.len().max(1);
        Self {
            first,
            rows: r.demand.len() / m,
            demand: Cow::Borrowed(&r.demand),
            average: Cow::Borrowed(&r.average),
            gradient: Cow::Borrowed(&r.gradient),
            optimum: x.map(Cow::Borrowed),
        }
    }

    /// The one part of a run's result with every agent in it.
    pub fn whole(r: &'a RunResult) -> Self {
        Self::of(r, 0, r.optimum.as_ref().map(|o| o.x.as_slice()))
    }

    /// The agents after the part's last.
    pub fn end(&self) -> usize {
        self.first + self.rows
    }

    /// Cell `(i, j)` of the part (its `i`-th agent): demand, average, gradient, `x*`.
    pub(crate) fn cell(&self, i: usize, j: usize) -> [Option<f64>; 4] {
        let k = j * self.rows + i;
        [
            Some(self.demand[k]),
            Some(self.average[k]),
            Some(self.gradient[k]),
            self.optimum.as_ref().map(|x| x[k]),
        ]
    }
}

/// Agent parts that are not in agent order, from 0 without gaps, are a bug of the caller.
pub(crate) fn out_of_order(expected: usize, got: usize) -> io::Error {
    io::Error::other(format!(
        "internal error: agents {got}.. arrived where agents {expected}.. were due"
    ))
}

/// Agent parts that end before agent `to` (at `from`) are a bug of the caller.
pub(crate) fn missing(from: usize, to: usize) -> io::Error {
    io::Error::other(format!(
        "internal error: the final state of agents {from}..{to} never arrived"
    ))
}

/// `agents.csv`: one row per agent and resource (agent-major) with the final state, from
/// `parts` in agent order (one [`AgentPart::whole`], or a sharded run's parts).
pub fn write_agents<'a>(
    w: &mut dyn Write,
    n: usize,
    resources: &[String],
    parts: &mut dyn Iterator<Item = AgentPart<'a>>,
) -> io::Result<()> {
    let mut row = Row::new(w, &AGENTS_COLUMNS)?;
    let mut next = 0;
    for p in parts {
        if p.first != next {
            return Err(out_of_order(next, p.first));
        }
        for i in 0..p.rows {
            for (j, name) in resources.iter().enumerate() {
                let [d, a, g, x] = p.cell(i, j);
                row.int((p.first + i) as u64)?;
                row.s(name)?;
                row.opt(d)?;
                row.opt(a)?;
                row.opt(g)?;
                row.opt(x)?;
                row.end()?;
            }
        }
        next = p.end();
    }
    if next != n {
        return Err(missing(next, n));
    }
    row.finish()
}

/// Columns of `traces.csv`.
pub const TRACES_COLUMNS: [&str; 6] = ["step", "agent", "resource", "demand", "average", "gradient"];

/// `traces.csv`: every step `0..=steps` of every traced agent, per resource, from `traces`
/// in order (a run's own, or a sharded run's as each arrives from its owner).
pub fn write_traces<'a>(
    w: &mut dyn Write,
    resources: &[String],
    traces: &mut dyn Iterator<Item = Cow<'a, Trace>>,
) -> io::Result<()> {
    let m = resources.len();
    let mut row = Row::new(w, &TRACES_COLUMNS)?;
    for t in traces {
        for k in 0..t.len(m) {
            for (j, name) in resources.iter().enumerate() {
                let at = k * m + j;
                row.int(k as u64)?;
                row.int(t.agent as u64)?;
                row.s(name)?;
                row.f(t.demand[at])?;
                row.f(t.average[at])?;
                row.f(t.gradient[at])?;
                row.end()?;
            }
        }
    }
    row.finish()
}

/// `optimum.csv` of the `optimum` command: `agent,resource,optimum`.
pub fn write_optimum(w: &mut dyn Write, scenario: &Scenario, optimum: &Optimum) -> io::Result<()> {
    let (n, m) = (scenario.n_agents(), scenario.n_resources());
    let mut row = Row::new(w, &["agent", "resource", "optimum"])?;
    for i in 0..n {
        for j in 0..m {
            row.int(i as u64)?;
            row.s(&scenario.resources()[j].name)?;
            row.f(optimum.x[j * n + i])?;
            row.end()?;
        }
    }
    row.finish()
}

/// Made-up final state of `n` agents x `m` resources (demand, average, gradient, `x*`, each
/// column-major; every value distinct, some non-finite), for the tests of the agent tables.
#[cfg(test)]
pub(crate) fn made_up_state(n: usize, m: usize) -> [Vec<f64>; 4] {
    std::array::from_fn(|k| {
        (0..n * m)
            .map(|c| match c % 97 {
                5 if k == 2 => f64::NAN,
                7 if k == 3 => f64::INFINITY,
                _ => (c as f64 + 0.25 * k as f64) / 7.0,
            })
            .collect()
    })
}

/// `state` of `n` agents cut into parts at the agents `cuts` (ascending; a repeated cut
/// makes an empty part), each part column-major over its own agents, as the ranks hold it.
#[cfg(test)]
pub(crate) fn cut(state: &[Vec<f64>; 4], n: usize, m: usize, cuts: &[usize]) -> Vec<AgentPart<'static>> {
    let mut bounds = vec![0];
    bounds.extend_from_slice(cuts);
    bounds.push(n);
    bounds
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let part = |k: usize| -> Cow<'static, [f64]> {
                Cow::Owned((0..m).flat_map(|j| state[k][j * n + a..j * n + b].to_vec()).collect())
            };
            AgentPart {
                first: a,
                rows: b - a,
                demand: part(0),
                average: part(1),
                gradient: part(2),
                optimum: Some(part(3)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agents_csv(n: usize, m: usize, parts: Vec<AgentPart<'static>>) -> io::Result<Vec<u8>> {
        let resources: Vec<String> = (0..m).map(|j| format!("r{j}")).collect();
        let mut out = Vec::new();
        write_agents(&mut out, n, &resources, &mut parts.into_iter())?;
        Ok(out)
    }

    /// A sharded run's parts (uneven, one empty) make the same bytes as one whole part, and
    /// the rows are agent-major with the right cells.
    #[test]
    fn agents_csv_from_parts_is_the_whole_table() {
        let (n, m) = (5_000, 3);
        let state = made_up_state(n, m);
        let whole = agents_csv(n, m, cut(&state, n, m, &[])).unwrap();
        let parts = agents_csv(n, m, cut(&state, n, m, &[2048, 2048, 4096, 4999])).unwrap();
        assert!(whole == parts, "{} vs {} bytes", whole.len(), parts.len());
        let text = String::from_utf8(whole).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1 + n * m);
        assert_eq!(lines[0], "agent,resource,demand,average,gradient,optimum");
        // Agent 4997, resource 1: cell 1 * n + 4997 of each array.
        let c = (n + 4997) as f64;
        let mut want = String::from("4997,r1");
        for k in 0..4 {
            want.push(',');
            num(&mut want, (c + 0.25 * k as f64) / 7.0);
        }
        assert_eq!(lines[1 + 4997 * m + 1], want);
        // Non-finite values are empty cells: agent 5 resource 0 (cell 5) has a NaN gradient,
        // agent 7 resource 0 (cell 7) an infinite x*.
        let cells = |agent: usize| lines[1 + agent * m].split(',').map(str::to_string).collect::<Vec<_>>();
        let (five, seven) = (cells(5), cells(7));
        assert_eq!((five.len(), five[4].as_str()), (6, ""), "{five:?}");
        assert!(!five[3].is_empty() && !five[5].is_empty(), "{five:?}");
        assert_eq!((seven.len(), seven[5].as_str()), (6, ""), "{seven:?}");
    }

    #[test]
    fn agent_parts_out_of_order_or_missing_are_an_error() {
        let (n, m) = (300, 2);
        let state = made_up_state(n, m);
        let mut parts = cut(&state, n, m, &[100, 200]);
        parts.swap(1, 2);
        let e = agents_csv(n, m, parts).unwrap_err().to_string();
        assert!(e.contains("agents 200.. arrived where agents 100.. were due"), "{e}");
        let mut parts = cut(&state, n, m, &[100, 200]);
        parts.pop();
        let e = agents_csv(n, m, parts).unwrap_err().to_string();
        assert!(e.contains("the final state of agents 200..300 never arrived"), "{e}");
    }

    #[test]
    fn numbers_read_back_exactly_and_never_as_nan() {
        let vals = [
            0.0,
            -0.0,
            1.0,
            0.1,
            1.0 / 3.0,
            1.0 / 90.0,
            2.5e-7,
            -1.234e-300,
            f64::MIN_POSITIVE,
            5e-324,
            1e16,
            1.7976931348623157e308,
            123456789.125,
            -42.0,
        ];
        for v in vals {
            let mut s = String::new();
            num(&mut s, v);
            assert!(s.len() <= 24, "{s}");
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{v} -> {s}");
        }
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut s = String::new();
            num(&mut s, v);
            assert_eq!(s, "");
        }
        assert_eq!(crate::summary::fin(f64::NAN), None);
    }
}
