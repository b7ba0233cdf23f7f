//! Separable agents in long format: a CSV with header `agent,resource,coef,power`, one row
//! per term, agents and resources numbered from 0.

use super::polynomial::{SeparablePolynomial, Term};
use crate::bounded::{self, Bounded, Exceeded, MAX_CSV_LINE};
use crate::error::{AimdError, Result};
use crate::memory::{self, MemoryLimit};
use std::path::Path;

/// Peak bytes of memory per byte of a terms CSV while it is read.
const BYTES_PER_CSV_BYTE: u64 = 8;

const HEADER: [&str; 4] = ["agent", "resource", "coef", "power"];

/// Reads a terms CSV into separable polynomial costs. The number of agents and resources is
/// one more than the largest index; an agent or resource that is skipped is an error. Lines
/// are at most [`MAX_CSV_LINE`](crate::bounded::MAX_CSV_LINE) bytes and the file at most an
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
    let path = path.as_ref();
    let mut reader = open(path)?;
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
    let mut terms = Vec::new();
    let (mut n, mut m) = (0usize, 0usize);
    for rec in reader.records() {
        let t = term(path, &rec.map_err(|e| csv_error(path, e, 0))?)?;
        n = n.max(t.agent + 1);
        m = m.max(t.resource + 1);
        terms.push(t);
    }
    if terms.is_empty() {
        return Err(AimdError::parse(path, 1, "no terms: the file has a header but no rows"));
    }
    SeparablePolynomial::from_terms(n, m, &terms).map_err(|e| match e {
        AimdError::InvalidInput { message, .. } => AimdError::input(path.display().to_string(), message),
        other => other.renamed(|name| match name {
            "n" => format!("{}: agents (one more than the largest agent index)", path.display()),
            "m" => format!(
                "{}: resources (one more than the largest resource index)",
                path.display()
            ),
            other => other.to_string(),
        }),
    })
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
    if let Ok(meta) = file.metadata() {
        if meta.is_file() {
            memory::check(
                &path.display().to_string(),
                format!("a file of {} bytes", meta.len()),
                u128::from(meta.len()) * u128::from(BYTES_PER_CSV_BYTE),
            )?;
        }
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
fn term(path: &Path, rec: &csv::StringRecord) -> Result<Term> {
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
