//! The output tables as Parquet (`--format parquet`): the same columns as the CSV files,
//! typed (integers as `uint64`, numbers as `double`, names as `string`), snappy-compressed,
//! written in batches so that a table of millions of rows is never held twice. Non-finite
//! numbers are written as nulls, as the CSV files leave them empty.

use aimd_core::{RunResult, SeriesValues, SweepColumn, SweepTable, Timeseries, Trace};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::borrow::Cow;
use std::collections::VecDeque;
use std::io::{self, Write};
use std::ops::Range;
use std::sync::Arc;

use crate::output::{AGENTS_COLUMNS, AgentPart, TRACES_COLUMNS, missing, out_of_order};

/// Rows per batch handed to the Parquet writer.
const BATCH_ROWS: usize = 1 << 16;

/// The type of a column.
#[derive(Clone, Copy)]
enum Kind {
    U64,
    F64,
    Str,
}

/// Builds one column's values for a range of rows.
enum Values {
    U64(Vec<u64>),
    F64(Vec<Option<f64>>),
    Str(Vec<String>),
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn to_io(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("parquet: {e}"))
}

/// Writes `rows` rows of the columns `fields` to `w`; `column(c, rows)` gives column `c`'s
/// values for a range of rows.
fn write_table(
    w: &mut dyn Write,
    fields: &[(String, Kind)],
    rows: usize,
    mut column: impl FnMut(usize, Range<usize>) -> io::Result<Values>,
) -> io::Result<()> {
    let schema = Arc::new(Schema::new(
        fields
            .iter()
            .map(|(name, kind)| match kind {
                Kind::U64 => Field::new(name, DataType::UInt64, false),
                Kind::F64 => Field::new(name, DataType::Float64, true),
                Kind::Str => Field::new(name, DataType::Utf8, false),
            })
            .collect::<Vec<_>>(),
    ));
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("aimd-cli {}", env!("CARGO_PKG_VERSION")))
        .build();
    // The writer needs a `Send` sink: it writes into a buffer that is drained into `w`
    // after every batch (it counts offsets itself, so draining does not disturb it).
    let mut writer = ArrowWriter::try_new(Vec::with_capacity(1 << 20), schema.clone(), Some(props)).map_err(to_io)?;
    let mut start = 0;
    loop {
        let end = (start + BATCH_ROWS).min(rows);
        let arrays = (0..fields.len())
            .map(|c| -> io::Result<ArrayRef> {
                Ok(match column(c, start..end)? {
                    Values::U64(v) => Arc::new(UInt64Array::from(v)),
                    Values::F64(v) => Arc::new(Float64Array::from(v)),
                    Values::Str(v) => Arc::new(StringArray::from(v)),
                })
            })
            .collect::<io::Result<Vec<_>>>()?;
        let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(to_io)?;
        writer.write(&batch).map_err(to_io)?;
        let buf = writer.inner_mut();
        w.write_all(buf)?;
        buf.clear();
        start = end;
        if start >= rows {
            break;
        }
    }
    let buf = writer.into_inner().map_err(to_io)?;
    w.write_all(&buf)
}

fn fields(names: &[&str], kind: impl Fn(&str) -> Kind) -> Vec<(String, Kind)> {
    names.iter().map(|n| (n.to_string(), kind(n))).collect()
}

/// The agent parts that hold the rows of the batch being written, fetched in agent order as
/// the batches advance and dropped once behind them: a sharded run's parts arrive one at a
/// time and only those a batch spans are held.
struct Held<'a, 'p> {
    parts: &'p mut dyn Iterator<Item = AgentPart<'a>>,
    held: VecDeque<AgentPart<'a>>,
    /// The first agent not fetched yet.
    next: usize,
}

impl<'a> Held<'a, '_> {
    /// Holds the parts of `agents`, dropping those before them.
    fn cover(&mut self, agents: Range<usize>) -> io::Result<()> {
        while self.held.front().is_some_and(|p| p.end() <= agents.start) {
            self.held.pop_front();
        }
        while self.next < agents.end {
            let p = self.parts.next().ok_or_else(|| missing(self.next, agents.end))?;
            if p.first != self.next {
                return Err(out_of_order(self.next, p.first));
            }
            self.next = p.end();
            self.held.push_back(p);
        }
        Ok(())
    }

    /// Demand, average, gradient and `x*` of agent `i` (held), resource `j`.
    fn cell(&self, i: usize, j: usize) -> [Option<f64>; 4] {
        self.held
            .iter()
            .find(|p| p.end() > i)
            .map_or([None; 4], |p| p.cell(i - p.first, j))
    }
}

/// `agents.parquet`: the columns of `agents.csv`, from `parts` in agent order.
pub fn write_agents<'a>(
    w: &mut dyn Write,
    n: usize,
    resources: &[String],
    parts: &mut dyn Iterator<Item = AgentPart<'a>>,
) -> io::Result<()> {
    let m = resources.len();
    let f = fields(&AGENTS_COLUMNS, |c| match c {
        "agent" => Kind::U64,
        "resource" => Kind::Str,
        _ => Kind::F64,
    });
    let mut held = Held {
        parts,
        held: VecDeque::new(),
        next: 0,
    };
    write_table(w, &f, n * m, |c, rows| {
        if c == 0 && !rows.is_empty() {
            held.cover(rows.start / m..(rows.end - 1) / m + 1)?;
        }
        let value = |k: usize| {
            rows.clone()
                .map(|row| held.cell(row / m, row % m)[k].and_then(finite))
                .collect()
        };
        Ok(match AGENTS_COLUMNS[c] {
            "agent" => Values::U64(rows.map(|row| (row / m) as u64).collect()),
            "resource" => Values::Str(rows.map(|row| resources[row % m].clone()).collect()),
            "demand" => Values::F64(value(0)),
            "average" => Values::F64(value(1)),
            "gradient" => Values::F64(value(2)),
            _ => Values::F64(value(3)),
        })
    })
}

/// `traces.parquet`: the columns of `traces.csv`, from `count` traces of `steps` steps each
/// (`0..steps`, so `steps` is the run's steps plus one) arriving in order from `traces`;
/// only the traces a batch of rows spans are held.
pub fn write_traces<'a>(
    w: &mut dyn Write,
    resources: &[String],
    (count, steps): (usize, usize),
    traces: &mut dyn Iterator<Item = Cow<'a, Trace>>,
) -> io::Result<()> {
    let m = resources.len();
    let per = steps * m;
    let f = fields(&TRACES_COLUMNS, |c| match c {
        "step" | "agent" => Kind::U64,
        "resource" => Kind::Str,
        _ => Kind::F64,
    });
    // The traces held: `first` is the index of the front one.
    let (mut held, mut first) = (VecDeque::<Cow<'a, Trace>>::new(), 0usize);
    write_table(w, &f, count * per, |c, rows| {
        if c == 0 && !rows.is_empty() {
            let (lo, hi) = (rows.start / per, (rows.end - 1) / per + 1);
            while first < lo && !held.is_empty() {
                held.pop_front();
                first += 1;
            }
            while first + held.len() < hi {
                let t = traces.next().ok_or_else(|| {
                    io::Error::other(format!("internal error: trace {} never arrived", first + held.len()))
                })?;
                if t.demand.len() != per {
                    return Err(io::Error::other(format!(
                        "internal error: the trace of agent {} holds {} values where {per} were due",
                        t.agent,
                        t.demand.len()
                    )));
                }
                held.push_back(t);
            }
        }
        let trace = |row: usize| &held[row / per - first];
        let value = |pick: fn(&Trace) -> &[f64]| rows.clone().map(|row| finite(pick(trace(row))[row % per])).collect();
        Ok(match TRACES_COLUMNS[c] {
            "step" => Values::U64(rows.map(|row| ((row % per) / m) as u64).collect()),
            "agent" => Values::U64(rows.map(|row| trace(row).agent as u64).collect()),
            "resource" => Values::Str(rows.map(|row| resources[row % m].clone()).collect()),
            "demand" => Values::F64(value(|t| &t.demand)),
            "average" => Values::F64(value(|t| &t.average)),
            _ => Values::F64(value(|t| &t.gradient)),
        })
    })
}

/// The Parquet types of the timeseries columns, by the core's column types.
fn timeseries_fields(ts: &Timeseries) -> Vec<(String, Kind)> {
    ts.columns()
        .iter()
        .map(|c| {
            let kind = match c.values {
                SeriesValues::Count(_) => Kind::U64,
                SeriesValues::Resource(_) => Kind::Str,
                SeriesValues::Real(_) | SeriesValues::MaybeReal(_) => Kind::F64,
            };
            (c.name.to_string(), kind)
        })
        .collect()
}

/// Column `c` of a timeseries for a range of rows.
fn timeseries_values(ts: &Timeseries, resources: &[String], c: usize, rows: Range<usize>) -> Values {
    match ts.columns()[c].values {
        SeriesValues::Count(v) => Values::U64(v[rows].to_vec()),
        SeriesValues::Resource(v) => Values::Str(v[rows].iter().map(|&j| resources[j].clone()).collect()),
        SeriesValues::Real(v) => Values::F64(v[rows].iter().map(|&x| finite(x)).collect()),
        SeriesValues::MaybeReal(Some(v)) => Values::F64(v[rows].iter().map(|&x| finite(x)).collect()),
        SeriesValues::MaybeReal(None) => Values::F64(vec![None; rows.len()]),
    }
}

/// `timeseries.parquet`: the columns of `timeseries.csv`.
pub fn write_timeseries(w: &mut dyn Write, r: &RunResult) -> io::Result<()> {
    let ts = Timeseries::from_records(&r.records);
    let f = timeseries_fields(&ts);
    write_table(w, &f, ts.len(), |c, rows| {
        Ok(timeseries_values(&ts, &r.resources, c, rows))
    })
}

/// `sweep.parquet`: `run`, the swept settings, then the timeseries columns.
pub fn write_sweep(w: &mut dyn Write, t: &SweepTable, resources: &[String]) -> io::Result<()> {
    let mut f = vec![("run".to_string(), Kind::U64)];
    for (name, col) in &t.columns {
        let kind = match col {
            SweepColumn::Int(_) => Kind::U64,
            SweepColumn::Float(_) => Kind::F64,
            SweepColumn::Text(_) => Kind::Str,
        };
        f.push((name.clone(), kind));
    }
    let grid = t.columns.len();
    f.extend(timeseries_fields(&t.series));
    write_table(w, &f, t.run.len(), |c, rows| {
        Ok(match c {
            0 => Values::U64(t.run[rows].to_vec()),
            c if c <= grid => match &t.columns[c - 1].1 {
                SweepColumn::Int(v) => Values::U64(v[rows].to_vec()),
                SweepColumn::Float(v) => Values::F64(v[rows].iter().map(|&x| finite(x)).collect()),
                SweepColumn::Text(v) => Values::Str(v[rows].to_vec()),
            },
            c => timeseries_values(&t.series, resources, c - 1 - grid, rows),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::Array;
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, UInt64Type};
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

    fn read(bytes: Vec<u8>) -> Vec<RecordBatch> {
        let mut file = tempfile::tempfile().unwrap();
        file.write_all(&bytes).unwrap();
        let reader = ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap();
        reader.map(|b| b.unwrap()).collect()
    }

    /// A sharded run's parts (uneven, one empty, batches of rows spanning several parts and
    /// parts spanning several batches) make the same bytes as one whole part, with the rows
    /// in agent order; out-of-order or missing parts are an error.
    #[test]
    fn agents_parquet_from_parts_is_the_whole_table() {
        use crate::output::{cut, made_up_state};
        let (n, m) = (30_000, 3);
        let resources: Vec<String> = (0..m).map(|j| format!("r{j}")).collect();
        let state = made_up_state(n, m);
        let write = |parts: Vec<AgentPart<'static>>| -> io::Result<Vec<u8>> {
            let mut out = Vec::new();
            write_agents(&mut out, n, &resources, &mut parts.into_iter())?;
            Ok(out)
        };
        let whole = write(cut(&state, n, m, &[])).unwrap();
        let cuts = [2048, 2048, 4096, 6144, 28_000, 29_999];
        let parts = write(cut(&state, n, m, &cuts)).unwrap();
        assert!(whole == parts, "{} vs {} bytes", whole.len(), parts.len());
        let batches = read(whole);
        assert_eq!(batches.iter().map(|b| b.num_rows()).sum::<usize>(), n * m);
        let mut row = 0;
        for b in &batches {
            let agent = b.column(0).as_primitive::<UInt64Type>();
            let x = b.column(5).as_primitive::<Float64Type>();
            for r in 0..b.num_rows() {
                let (i, j) = (row / m, row % m);
                assert_eq!(agent.value(r), i as u64);
                let want = state[3][j * n + i];
                match want.is_finite() {
                    true => assert_eq!(x.value(r).to_bits(), want.to_bits(), "row {row}"),
                    false => assert!(x.is_null(r), "row {row}"),
                }
                row += 1;
            }
        }
        let mut swapped = cut(&state, n, m, &cuts);
        swapped.swap(3, 4);
        let e = write(swapped).unwrap_err().to_string();
        assert!(e.contains("agents 6144.. arrived where agents 4096.. were due"), "{e}");
        let mut short = cut(&state, n, m, &cuts);
        short.pop();
        let e = write(short).unwrap_err().to_string();
        assert!(
            e.contains("the final state of agents 29999..30000 never arrived"),
            "{e}"
        );
    }

    /// Traces arriving one at a time, batches of rows spanning several traces and traces
    /// spanning several batches: every row reads back in order (trace, step, resource); a
    /// missing or short trace is an error.
    #[test]
    fn traces_parquet_reads_back_from_traces_in_order() {
        let (count, steps, m) = (5, 30_001, 2);
        let resources: Vec<String> = (0..m).map(|j| format!("r{j}")).collect();
        let value = |t: usize, at: usize, k: usize| (t * 1_000_000 + at) as f64 + k as f64 / 4.0;
        let traces: Vec<Trace> = (0..count)
            .map(|t| Trace {
                agent: 10 * t + 3,
                demand: (0..steps * m).map(|at| value(t, at, 0)).collect(),
                average: (0..steps * m).map(|at| value(t, at, 1)).collect(),
                gradient: (0..steps * m).map(|at| value(t, at, 2)).collect(),
            })
            .collect();
        let write = |ts: &[Trace], count: usize| -> io::Result<Vec<u8>> {
            let mut out = Vec::new();
            write_traces(&mut out, &resources, (count, steps), &mut ts.iter().map(Cow::Borrowed))?;
            Ok(out)
        };
        let batches = read(write(&traces, count).unwrap());
        assert!(batches.len() >= 3);
        let mut row = 0;
        for b in &batches {
            let step = b.column(0).as_primitive::<UInt64Type>();
            let agent = b.column(1).as_primitive::<UInt64Type>();
            let res = b.column(2).as_string::<i32>();
            let grad = b.column(5).as_primitive::<Float64Type>();
            for r in 0..b.num_rows() {
                let (t, at) = (row / (steps * m), row % (steps * m));
                assert_eq!((agent.value(r), step.value(r)), ((10 * t + 3) as u64, (at / m) as u64));
                assert_eq!(res.value(r), format!("r{}", at % m));
                assert_eq!(grad.value(r), value(t, at, 2));
                row += 1;
            }
        }
        assert_eq!(row, count * steps * m);
        let e = write(&traces[..4], count).unwrap_err().to_string();
        assert!(e.contains("trace 4 never arrived"), "{e}");
        let mut short = traces.clone();
        short[2].demand.pop();
        let e = write(&short, count).unwrap_err().to_string();
        assert!(
            e.contains("the trace of agent 23 holds 60001 values where 60002 were due"),
            "{e}"
        );
    }

    #[test]
    fn a_table_reads_back_with_its_types_nulls_and_every_batch() {
        let rows = BATCH_ROWS * 2 + 7;
        let f = vec![
            ("i".to_string(), Kind::U64),
            ("x".to_string(), Kind::F64),
            ("s".to_string(), Kind::Str),
        ];
        let mut out = Vec::new();
        write_table(&mut out, &f, rows, |c, r| {
            Ok(match c {
                0 => Values::U64(r.map(|i| i as u64).collect()),
                1 => Values::F64(
                    r.map(|i| finite(if i % 5 == 0 { f64::NAN } else { i as f64 / 3.0 }))
                        .collect(),
                ),
                _ => Values::Str(r.map(|i| format!("r{}", i % 3)).collect()),
            })
        })
        .unwrap();
        let batches = read(out);
        let total: usize = batches.iter().map(|b| b.num_rows()).sum();
        assert_eq!(total, rows);
        let mut i = 0u64;
        for b in &batches {
            assert_eq!(b.schema().field(0).data_type(), &DataType::UInt64);
            let ids = b.column(0).as_primitive::<UInt64Type>();
            let xs = b.column(1).as_primitive::<Float64Type>();
            let ss = b.column(2).as_string::<i32>();
            for r in 0..b.num_rows() {
                assert_eq!(ids.value(r), i);
                if i.is_multiple_of(5) {
                    assert!(xs.is_null(r));
                } else {
                    assert_eq!(xs.value(r).to_bits(), (i as f64 / 3.0).to_bits());
                }
                assert_eq!(ss.value(r), format!("r{}", i % 3));
                i += 1;
            }
        }
    }
}
