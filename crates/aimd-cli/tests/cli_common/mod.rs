//! Helpers shared by the end-to-end tests of `aimd-cli` (`crates/aimd-cli/tests/*.rs`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub mod live;

/// The `aimd-cli` binary of the current sources: cargo builds it for this package's
/// integration tests and names it in `CARGO_BIN_EXE_aimd-cli`.
pub fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_aimd-cli"))
}

/// A command running the binary.
pub fn cli() -> assert_cmd::Command {
    assert_cmd::Command::new(bin())
}

/// A file of the repository (paths from the workspace root, e.g. `tests/data/small.toml`).
pub fn repo(path: &str) -> PathBuf {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR")); // crates/aimd-cli
    crate_dir
        .parent()
        .and_then(Path::parent)
        .expect("the workspace root")
        .join(path)
}

/// A CSV: its header and its rows.
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    pub fn read(path: &Path) -> Csv {
        let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let header = r.headers().unwrap().iter().map(String::from).collect();
        let rows = r
            .records()
            .map(|rec| rec.unwrap().iter().map(String::from).collect())
            .collect();
        Csv { header, rows }
    }

    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    /// The cell of `row` in column `name`, as an `f64` (panics on an empty cell).
    pub fn f(&self, row: usize, name: &str) -> f64 {
        let cell = &self.rows[row][self.col(name)];
        cell.parse()
            .unwrap_or_else(|_| panic!("row {row} {name} = {cell:?} is not a number"))
    }

    pub fn s(&self, row: usize, name: &str) -> &str {
        &self.rows[row][self.col(name)]
    }
}

/// Bitwise equality of two numbers, with a message naming what is compared.
#[track_caller]
pub fn same(a: f64, b: f64, what: &str) {
    assert_eq!(a.to_bits(), b.to_bits(), "{what}: {a} != {b}");
}

/// `summary.json` of a run.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

pub fn json_f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

pub fn json_u64s(v: &serde_json::Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect()
}

/// No output file may hold NaN or infinities, nor a temporary file be left behind.
pub fn assert_clean_outputs(dir: &Path) {
    for entry in walk(dir) {
        let name = entry.file_name().unwrap().to_string_lossy().to_string();
        assert!(!name.ends_with(".tmp"), "temporary file left: {}", entry.display());
        let text = std::fs::read_to_string(&entry).unwrap();
        for bad in ["NaN", "nan", "inf"] {
            assert!(!text.contains(bad), "{} contains {bad}", entry.display());
        }
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
