//! `--format parquet`: the Parquet tables hold what the CSV tables hold (built with the
//! `parquet` feature, which the test command turns on).

mod cli_common;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use cli_common::*;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::Path;

fn read_parquet(path: &Path) -> Vec<RecordBatch> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

/// A Parquet table must hold exactly the CSV table: same header, same rows, integers and
/// names as written, numbers to the bit, nulls where the CSV cell is empty.
fn assert_same_table(parquet: &Path, csv: &Path) {
    let batches = read_parquet(parquet);
    let csv = Csv::read(csv);
    let schema = batches[0].schema();
    let header: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    assert_eq!(header, csv.header, "{}", parquet.display());
    let mut row = 0;
    for b in &batches {
        for r in 0..b.num_rows() {
            for (c, cell) in csv.rows[row].iter().enumerate() {
                let col = b.column(c);
                let what = format!("{} row {row} column {}", parquet.display(), header[c]);
                if cell.is_empty() {
                    assert!(col.is_null(r), "{what}: null expected");
                } else if let Some(a) = col.as_primitive_opt::<UInt64Type>() {
                    assert_eq!(a.value(r).to_string(), *cell, "{what}");
                } else if let Some(a) = col.as_primitive_opt::<Float64Type>() {
                    same(a.value(r), cell.parse().unwrap(), &what);
                } else {
                    assert_eq!(col.as_string::<i32>().value(r), cell, "{what}");
                }
            }
            row += 1;
        }
    }
    assert_eq!(row, csv.rows.len(), "{}: rows", parquet.display());
}

#[test]
fn parquet_tables_hold_what_the_csv_tables_hold() {
    let (csv_out, pq_out) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let path = repo("tests/data/small.toml");
    cli()
        .arg("run")
        .arg(&path)
        .arg("-o")
        .arg(csv_out.path())
        .arg("-q")
        .assert()
        .success();
    cli()
        .arg("run")
        .arg(&path)
        .arg("-o")
        .arg(pq_out.path())
        .args(["-q", "--format", "parquet"])
        .assert()
        .success();
    for run in ["det", "sto", "classic"] {
        for table in ["agents", "timeseries", "traces"] {
            let pq = pq_out.path().join(run).join(format!("{table}.parquet"));
            let csv = csv_out.path().join(run).join(format!("{table}.csv"));
            if table == "traces" && run == "classic" {
                assert!(!pq.exists() && !csv.exists(), "nothing traced in classic");
                continue;
            }
            assert!(!pq_out.path().join(run).join(format!("{table}.csv")).exists());
            assert_same_table(&pq, &csv);
        }
        assert!(pq_out.path().join(run).join("summary.json").exists());
    }
    // Writing CSV over a Parquet directory leaves no stale Parquet table behind.
    cli()
        .arg("run")
        .arg(&path)
        .arg("-o")
        .arg(pq_out.path())
        .arg("-q")
        .assert()
        .success();
    assert!(!pq_out.path().join("det/agents.parquet").exists());
    assert!(pq_out.path().join("det/agents.csv").exists());

    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sweep = repo("tests/data/sweep.toml");
    cli()
        .arg("run")
        .arg(&sweep)
        .arg("-o")
        .arg(a.path())
        .arg("-q")
        .assert()
        .success();
    cli()
        .arg("run")
        .arg(&sweep)
        .arg("-o")
        .arg(b.path())
        .args(["-q", "--format", "parquet"])
        .assert()
        .success();
    assert_same_table(&b.path().join("sweep.parquet"), &a.path().join("sweep.csv"));
}
