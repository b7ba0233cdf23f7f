//! Separable agents in long format: a CSV with header `agent,resource,coef,power`, one row
//! per term, agents and resources numbered from 0.

use super::polynomial::{MAX_POWERS_PER_RESOURCE, SeparablePolynomial, Term, check_span};
use crate::error::{AimdError, Result};
use crate::limits::bounded::{self, Bounded, Exceeded, MAX_CSV_LINE};
use crate::limits::memory::{self, MemoryLimit};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

/// Peak bytes of memory per byte of a terms CSV while it is read.
const BYTES_PER_CSV_BYTE: u64 = 8;

const HEADER: [&str; 4] = ["agent", "resource", "coef", "power"];

/// Reads a terms CSV into separable polynomial costs. The number of agents and resources is
/// one more than the largest index; an agent or resource that is skipped is an error. Lines
/// are at most [`MAX_CSV_LINE`](crate::limits::bounded::MAX_CSV_LINE) bytes and the file at most an
/// eighth of the [`MemoryLimit`] in force (what it takes in memory while read).
///
/// ```
/// # use aimd_core::read_terms_csv;
/// let dir = std::env::temp_dir().join(format!("aimd-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("agents.csv");
/// std::fs::write(&path, "agent,resource,coef,power\n0,0,1.0,2\n1,0,2.5,1.5\n").unwrap();
/// let f = read_terms_csv(&path)?;
/// assert_eq!((f.n_agents(), f.n_resources()), (2, 1));
/// std::fs::write(&path, "agent,resource,coef,power\n0,0,-1.0,2\n").unwrap();
/// let err = read_terms_csv(&path).unwrap_err().to_string();
/// assert!(err.contains(":2:") && err.contains("coef"), "{err}");
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn read_terms_csv(path: impl AsRef<Path>) -> Result<SeparablePolynomial> {
    read(path.as_ref(), None)
}

/// [`read_terms_csv`] for a scenario of `resources` resources: a row's resource index must be
/// one of them (the error names its line), and the costs are over all of them.
pub(crate) fn read_terms_csv_over(path: &Path, resources: usize) -> Result<SeparablePolynomial> {
    read(path, Some(resources))
}

fn read(path: &Path, resources: Option<usize>) -> Result<SeparablePolynomial> {
    let mut reader = open(path)?;
    check_header(path, &mut reader)?;
    let mut terms = Vec::new();
    let (mut agent, mut resource) = (Largest::default(), Largest::default());
    for rec in reader.records() {
        let rec = rec.map_err(|e| csv_error(path, e, 0))?;
        let t = term(path, &rec, resources)?;
        agent.see(t.agent, &rec);
        resource.see(t.resource, &rec);
        terms.push(t);
    }
    if terms.is_empty() {
        return Err(AimdError::parse(path, 1, "no terms: the file has a header but no rows"));
    }
    let rows = terms.len() as u64;
    let n = agent.count(path, "agent", rows)?;
    let m = match resources {
        Some(m) => m,
        None => resource.count(path, "resource", rows)?,
    };
    SeparablePolynomial::from_terms(n, m, &terms).map_err(|e| renamed(path, e, &agent, &resource))
}

/// The largest agent (or resource) index of a terms file and the line that holds it: the
/// number of agents (resources) is one more, which messages about that number name.
#[derive(Default)]
struct Largest {
    index: Option<usize>,
    line: u64,
}

impl Largest {
    fn see(&mut self, index: usize, rec: &csv::StringRecord) {
        if self.index.is_none_or(|i| index > i) {
            self.index = Some(index);
            self.line = rec.position().map_or(0, |p| p.line());
        }
    }

    /// One more than the largest index, when the file's `rows` rows can give that many agents
    /// (resources) a term each; else an error naming the line, as every agent needs a strictly
    /// convex term on every resource.
    fn count(&self, path: &Path, what: &str, rows: u64) -> Result<usize> {
        let index = self.index.unwrap_or(0);
        if (index as u128) < u128::from(rows) {
            return Ok(index + 1);
        }
        let each = match what {
            "agent" => "every agent from 0 to the largest index needs a strictly convex term on every resource",
            _ => "every agent needs a strictly convex term on every resource from 0 to the largest index",
        };
        Err(AimdError::Parse {
            path: path.to_path_buf(),
            line: self.line,
            message: format!(
                "{what} = {index} is the largest {what} index, so the file would hold {} {what}s (one more \
                 than the largest index), but its {rows} row(s) can give at most {rows} a term: {each}; number \
                 the {what}s from 0 without gaps",
                index as u128 + 1
            ),
        })
    }

    /// How a size inferred from this index is named: `agents (one more than the largest
    /// agent index, 7 on line 3)`.
    fn named(&self, path: &Path, what: &str) -> String {
        format!(
            "{}: {what}s (one more than the largest {what} index, {} on line {})",
            path.display(),
            self.index.unwrap_or(0),
            self.line
        )
    }
}

/// [`read_terms_csv`] keeping the costs of a span of the agents only (one rank of a
/// sharded run): `span(n)` gives the global agents to keep of the file's `n` (see
/// [`SeparablePolynomial::span`]). The file is streamed twice: once for the number of
/// agents and resources and the powers each resource uses (every row checked as
/// [`read_terms_csv`] checks it), then for the span's terms, so that what is held is the
/// span's coefficients whatever the file's size (its lines are still bounded by
/// [`MAX_CSV_LINE`](crate::limits::bounded::MAX_CSV_LINE)). The same costs, bit for bit, as
/// `read_terms_csv(path)?.span(span(n))`; the convexity check is of the span's agents.
///
/// ```
/// # use aimd_core::{read_terms_csv, read_terms_csv_span};
/// let dir = std::env::temp_dir().join(format!("aimd-doc-window-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("agents.csv");
/// std::fs::write(&path, "agent,resource,coef,power\n0,0,1.0,2\n1,0,2.5,1.5\n2,0,3,2\n").unwrap();
/// let f = read_terms_csv_span(&path, &|n| n - 2..n)?;
/// assert_eq!((f.n_agents(), f.stored()), (3, 1..3));
/// assert_eq!(f.terms(), read_terms_csv(&path)?.span(1..3)?.terms());
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn read_terms_csv_span(
    path: impl AsRef<Path>,
    span: &dyn Fn(usize) -> Range<usize>,
) -> Result<SeparablePolynomial> {
    read_span(path.as_ref(), span, None)
}

/// [`read_terms_csv_span`] for a scenario of `resources` resources, as
/// [`read_terms_csv_over`].
pub(crate) fn read_terms_csv_span_over(
    path: &Path,
    span: &dyn Fn(usize) -> Range<usize>,
    resources: usize,
) -> Result<SeparablePolynomial> {
    read_span(path, span, Some(resources))
}

fn read_span(
    path: &Path,
    span: &dyn Fn(usize) -> Range<usize>,
    resources: Option<usize>,
) -> Result<SeparablePolynomial> {
    let (agent, resource, rows, found) = survey(path, resources)?;
    let n = agent.count(path, "agent", rows)?;
    let m = match resources {
        Some(m) => m,
        None => resource.count(path, "resource", rows)?,
    };
    let renamed = |e| renamed(path, e, &agent, &resource);
    memory::check("m", m, (m as u128).saturating_mul(48)).map_err(renamed)?;
    let mut powers: Vec<Vec<f64>> = vec![Vec::new(); m];
    for (j, mut ps) in found {
        ps.sort_by(f64::total_cmp);
        powers[j] = ps;
    }
    let agents = span(n);
    check_span(&path.display().to_string(), n, &agents)?;
    let slots: usize = powers.iter().map(Vec::len).sum();
    let cells = memory::product(&[agents.len() as u128, slots as u128, 8]);
    memory::check("n", agents.len(), cells).map_err(renamed)?;
    let mut coefs: Vec<Vec<Vec<f64>>> = powers
        .iter()
        .map(|ps| vec![vec![0.0; agents.len()]; ps.len()])
        .collect();
    let mut reader = stream(path)?;
    check_header(path, &mut reader)?;
    for rec in reader.records() {
        let t = term(path, &rec.map_err(|e| csv_error(path, e, 0))?, resources)?;
        if !agents.contains(&t.agent) {
            continue;
        }
        // The file has not changed between the passes unless a power is new here.
        let slot = powers
            .get(t.resource)
            .and_then(|ps| ps.iter().position(|&p| p == t.power))
            .ok_or_else(|| changed(path))?;
        coefs[t.resource][slot][t.agent - agents.start] += t.coef;
    }
    let slots = powers
        .into_iter()
        .zip(coefs)
        .map(|(ps, cs)| ps.into_iter().zip(cs).collect())
        .collect();
    SeparablePolynomial::from_slots_span(n, agents, slots).map_err(renamed)
}

/// What the first pass of [`read_terms_csv_span`] learns: the largest agent and resource
/// indices, the number of rows, and the distinct powers of each resource that has a term.
type Survey = (Largest, Largest, u64, BTreeMap<usize, Vec<f64>>);

/// The first pass of [`read_terms_csv_span`]: every row checked as [`read_terms_csv`]
/// checks it, nothing of it kept but what [`Survey`] says.
fn survey(path: &Path, resources: Option<usize>) -> Result<Survey> {
    let mut reader = stream(path)?;
    check_header(path, &mut reader)?;
    let (mut agent, mut resource, mut rows) = (Largest::default(), Largest::default(), 0u64);
    let mut powers: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for rec in reader.records() {
        let rec = rec.map_err(|e| csv_error(path, e, 0))?;
        let t = term(path, &rec, resources)?;
        agent.see(t.agent, &rec);
        resource.see(t.resource, &rec);
        rows += 1;
        if !powers.contains_key(&t.resource) {
            let held = powers.len() + 1;
            let name = format!("{}: resource indices", path.display());
            memory::check(
                &name,
                format!("{held} distinct ones"),
                (held as u128).saturating_mul(96),
            )?;
        }
        let ps = powers.entry(t.resource).or_default();
        if !ps.contains(&t.power) {
            if ps.len() == MAX_POWERS_PER_RESOURCE {
                return Err(AimdError::input(
                    path.display().to_string(),
                    format!(
                        "resource {} uses more than {MAX_POWERS_PER_RESOURCE} distinct powers; at most \
                         {MAX_POWERS_PER_RESOURCE} are supported",
                        t.resource
                    ),
                ));
            }
            ps.push(t.power);
        }
    }
    if rows == 0 {
        return Err(AimdError::parse(path, 1, "no terms: the file has a header but no rows"));
    }
    Ok((agent, resource, rows, powers))
}

/// The file changed while it was read twice.
fn changed(path: &Path) -> AimdError {
    AimdError::input(
        path.display().to_string(),
        "the file changed while it was read (a power that its first reading did not see)",
    )
}

/// Checks the header row.
fn check_header<R: std::io::Read>(path: &Path, reader: &mut csv::Reader<R>) -> Result<()> {
    let header = reader.headers().map_err(|e| csv_error(path, e, 1))?.clone();
    if header.iter().collect::<Vec<_>>() != HEADER {
        return Err(AimdError::parse(
            path,
            1,
            format!(
                "header is {:?}, expected \"agent,resource,coef,power\"",
                header.iter().collect::<Vec<_>>().join(",")
            ),
        ));
    }
    Ok(())
}

/// An error of the costs built from `path`, named by the file; the numbers of agents and
/// resources are named as inferred from the largest indices `agent` and `resource`.
fn renamed(path: &Path, e: AimdError, agent: &Largest, resource: &Largest) -> AimdError {
    match e {
        AimdError::InvalidInput { message, .. } => AimdError::input(path.display().to_string(), message),
        other => other.renamed(|name| match name {
            "n" => agent.named(path, "agent"),
            "m" => resource.named(path, "resource"),
            other => other.to_string(),
        }),
    }
}

/// A CSV reader of the file at `path` for a streamed read (nothing of it is kept): lines of
/// at most [`MAX_CSV_LINE`] bytes, any size.
fn stream(path: &Path) -> Result<csv::Reader<Bounded<std::io::BufReader<std::fs::File>>>> {
    let file = std::fs::File::open(path).map_err(|source| AimdError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(Bounded::new(
        std::io::BufReader::new(file),
        u64::MAX,
        MAX_CSV_LINE,
    )))
}

/// A CSV reader of the file at `path`, after checking its size against the memory limit in
/// force, reading at most an eighth of the limit in lines of at most [`MAX_CSV_LINE`]
/// bytes (a device such as `/dev/zero` has no size to check and stops at the bound).
fn open(path: &Path) -> Result<csv::Reader<Bounded<std::io::BufReader<std::fs::File>>>> {
    let file = std::fs::File::open(path).map_err(|source| AimdError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // A line of at least 8 bytes ("0,0,1,2\n") becomes a 32-byte term in a growing vector.
    let max_size = MemoryLimit::current().get() / BYTES_PER_CSV_BYTE;
    if let Ok(meta) = file.metadata()
        && meta.is_file()
    {
        memory::check(
            &path.display().to_string(),
            format!("a file of {} bytes", meta.len()),
            u128::from(meta.len()) * u128::from(BYTES_PER_CSV_BYTE),
        )?;
    }
    Ok(csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(Bounded::new(
        std::io::BufReader::new(file),
        max_size,
        MAX_CSV_LINE,
    )))
}

/// A bound crossed while reading `path`, else the CSV error at its line (`line` when the
/// error has no position).
fn csv_error(path: &Path, e: csv::Error, line: u64) -> AimdError {
    let pos = e.position().map_or(line, |p| p.line());
    if let csv::ErrorKind::Io(io) = e.kind() {
        match bounded::exceeded(io) {
            Some(Exceeded::Line { line, max }) => {
                return AimdError::parse(
                    path,
                    line,
                    format!("the line is longer than {max} bytes: expected agent,resource,coef,power"),
                );
            }
            Some(Exceeded::Size(max)) => {
                return AimdError::Memory {
                    name: path.display().to_string(),
                    value: format!("a file longer than {max} bytes"),
                    needed: u128::from(max) * u128::from(BYTES_PER_CSV_BYTE),
                    limit: MemoryLimit::current().get(),
                    origin: "the memory limit in force",
                };
            }
            None => {}
        }
    }
    AimdError::parse(path, pos, e.to_string())
}

/// The term of one row of `path`: indices >= 0, a finite coefficient >= 0 and a finite
/// power >= 1, else an error naming the line and the field.
fn term(path: &Path, rec: &csv::StringRecord, resources: Option<usize>) -> Result<Term> {
    let line = rec.position().map_or(0, |p| p.line());
    let parse_err = |message: String| AimdError::parse(path, line, message);
    let field = |k: usize| rec.get(k).unwrap_or("");
    let index = |k: usize| -> Result<usize> {
        field(k)
            .parse::<usize>()
            .map_err(|_| parse_err(format!("{} = {:?} is not a non-negative integer", HEADER[k], field(k))))
    };
    let real = |k: usize| -> Result<f64> {
        field(k)
            .parse::<f64>()
            .map_err(|_| parse_err(format!("{} = {:?} is not a number", HEADER[k], field(k))))
    };
    let t = Term {
        agent: index(0)?,
        resource: index(1)?,
        coef: real(2)?,
        power: real(3)?,
    };
    if let Some(m) = resources.filter(|&m| t.resource >= m) {
        return Err(parse_err(format!(
            "resource = {} is out of range: expected an index of the scenario's {m} [[resources]] (0..{m}, in \
             the order of the file)",
            t.resource
        )));
    }
    if !(t.coef.is_finite() && t.coef >= 0.0) {
        return Err(parse_err(format!(
            "coef = {} is out of range: expected a finite number >= 0",
            t.coef
        )));
    }
    if !(t.power.is_finite() && t.power >= 1.0) {
        return Err(parse_err(format!(
            "power = {} is out of range: expected a finite number >= 1",
            t.power
        )));
    }
    Ok(t)
}

/// Writes costs in the same long format (shortest round-trip number formatting).
pub fn write_terms_csv(costs: &SeparablePolynomial, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let io = |e: std::io::Error| AimdError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut w = csv::Writer::from_path(path).map_err(|e| io(e.into()))?;
    w.write_record(HEADER).map_err(|e| io(e.into()))?;
    for t in costs.terms() {
        w.write_record([
            t.agent.to_string(),
            t.resource.to_string(),
            t.coef.to_string(),
            t.power.to_string(),
        ])
        .map_err(|e| io(e.into()))?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A terms file with `body` under the header, in a directory of its own.
    fn file(name: &str, body: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("aimd-terms-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("agents.csv");
        std::fs::write(&path, format!("agent,resource,coef,power\n{body}")).unwrap();
        path
    }

    fn both(path: &Path, resources: Option<usize>) -> [String; 2] {
        let whole = read(path, resources).unwrap_err().to_string();
        let span = read_span(path, &|n| 0..n, resources).unwrap_err().to_string();
        [whole, span]
    }

    /// The number of agents is inferred from the largest agent index: an index the rows cannot
    /// reach is named with its line, whatever its size (10^12, or the largest integer, which
    /// plus one would overflow), both when the file is read whole and when it is streamed.
    #[test]
    fn an_agent_index_beyond_the_rows_is_named_with_its_line() {
        for (name, index) in [("tera", "1000000000000"), ("max", "18446744073709551615")] {
            let path = file(name, &format!("0,0,1,2\n{index},0,1,2\n1,0,1,2\n"));
            for e in both(&path, None) {
                assert!(
                    e.contains(&format!(
                        "agents.csv:3: agent = {index} is the largest agent index, so the file would hold"
                    )) && e.contains("(one more than the largest index), but its 3 row(s) can give at most 3 a term"),
                    "{e}"
                );
                assert!(!e.contains("memory"), "{e}");
            }
        }
    }

    #[test]
    fn a_resource_index_beyond_the_scenario_or_the_rows_is_named_with_its_line() {
        let path = file("res", "0,0,1,2\n0,1000000000000,1,2\n");
        for e in both(&path, Some(1)) {
            assert!(
                e.contains("agents.csv:3: resource = 1000000000000 is out of range: expected an index of the scenario's 1 [[resources]]"),
                "{e}"
            );
        }
        for e in both(&path, None) {
            assert!(
                e.contains("agents.csv:3: resource = 1000000000000 is the largest resource index"),
                "{e}"
            );
        }
        // A scenario with more resources than the file uses: the missing pair is named.
        let path = file("fewer", "0,0,1,2\n1,0,1,2\n");
        for e in both(&path, Some(2)) {
            assert!(e.contains("agent 0, resource 1 has no term"), "{e}");
        }
    }

    /// Within what the rows can reach, a number of agents too large for the memory limit is
    /// named as inferred, with the index and its line (a streamed file: read whole, the file's
    /// own size is the larger and is checked first).
    #[test]
    fn an_inferred_size_beyond_the_memory_limit_names_the_index_and_its_line() {
        let mut body = String::new();
        for i in 0..300 {
            body.push_str(&format!("{i},0,1,2\n"));
        }
        let path = file("mem", &body);
        let e = MemoryLimit::bytes(1 << 10)
            .scope(|| read_span(&path, &|n| 0..n, None))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("agents.csv: agents (one more than the largest agent index, 299 on line 301) = 300 needs"),
            "{e}"
        );
    }
}
