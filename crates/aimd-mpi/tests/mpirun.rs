//! `mpirun -np 1, 2, 3 aimd-mpi run` against `aimd-cli run` (the same library in this
//! process): every output file byte for byte the same, `summary.json` after dropping its wall
//! times; and a rank that fails ends the job non-zero, within a timeout, naming the rank.
//!
//! Needs `mpirun` (Open MPI: libopenmpi-dev openmpi-bin); `scripts/test.sh` runs these with
//! `--features mpi` when it is present, one test at a time. More ranks than cores are allowed
//! (`OMPI_MCA_rmaps_base_oversubscribe`), and running as root too (CI containers).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// One job at a time: each test starts up to 3 ranks, and the test command runs this file
/// with the rest of the workspace's tests, on its default test threads.
static ONE_JOB: Mutex<()> = Mutex::new(());

/// Holds the machine for one test (a test that failed still lets the next one run).
fn one_job() -> MutexGuard<'static, ()> {
    ONE_JOB.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

const BIN: &str = env!("CARGO_BIN_EXE_aimd-mpi");
/// A job that has not ended by then is taken as hung (debug builds, a shared machine).
const TIMEOUT: Duration = Duration::from_secs(240);

/// 60 agents (one chunk: rank 0 owns them all, the others run empty shards), both
/// algorithms, the optimum, a traced agent.
const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper.toml");

/// 4,200 agents (3 chunks, split 1+2 on 2 ranks and 1+1+1 on 3), with churn, a lossy and
/// late channel, windowed averages, the integral controller, traced agents in different
/// shards, the separable optimum re-solved as the population changes, both randomised
/// algorithms.
const CHURN: &str = r#"
[[resources]]
name = "RAM"
capacity = 2200
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 1400
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 1700
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112

[agents]
tourist = { count = 4200, seed = 3 }

[defaults]
steps = 150
record_every = 25
delay = 2
trace = [5, 2100, 4150]
optimum = "separable"
averaging = { kind = "window", steps = 40 }
channel = { loss = { model = "gilbert_elliott", good_to_bad = 0.05, bad_to_good = 0.3, loss_good = 0.01, loss_bad = 0.5 }, extra_delay = { model = "uniform", max = 3 } }
population = { random = { initial = 3600, arrival_rate = 2.0, mean_lifetime = 100, cap = 4200, seed = 9 } }

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
seed = 4
control = { policy = "integral", gain = 0.01 }

[[runs]]
name = "d-aimd"
algorithm = "deterministic"
population = { leave = [{ step = 50, agents = [1, 2100, 4097] }], join = [{ step = 100, agents = [2100] }] }
"#;

fn mpirun(np: usize, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new("mpirun");
    cmd.args(["-np", &np.to_string()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        // Waiting ranks give their core away: the machine may have fewer cores than ranks.
        .env("OMPI_MCA_mpi_yield_when_idle", "1");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.arg(BIN).args(args);
    run_with_timeout(cmd)
}

fn run_with_timeout(mut cmd: Command) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpirun (Open MPI) must be installed: apt-get install libopenmpi-dev openmpi-bin");
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "the job did not end within {TIMEOUT:?} (a hang)\nstderr:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn reference(scenario: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "aimd-cli",
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    assert_eq!(aimd_cli::main_from_args(args), 0, "aimd-cli run {scenario:?}");
}

/// Every file under `dir`, relative to it.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// `summary.json` less its wall times (the run's and the optimum solver's).
fn summary_less_times(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    assert!(o.remove("wall_seconds").is_some(), "{p:?} has wall_seconds");
    if let Some(opt) = o.get_mut("optimum").and_then(|x| x.as_object_mut()) {
        assert!(opt.remove("seconds").is_some(), "{p:?} optimum has seconds");
    }
    v
}

fn assert_same_outputs(want: &Path, got: &Path, what: &str) {
    let (a, b) = (files(want), files(got));
    assert_eq!(a, b, "{what}: the same files");
    for table in ["agents", "traces"] {
        let named = |f: &PathBuf| f.ends_with(format!("{table}.csv")) || f.ends_with(format!("{table}.parquet"));
        assert!(a.iter().any(named), "{what}: {a:?}");
    }
    for f in &a {
        let (x, y) = (want.join(f), got.join(f));
        if f.ends_with("summary.json") {
            assert_eq!(summary_less_times(&x), summary_less_times(&y), "{what}: {f:?}");
            continue;
        }
        let (x, y) = (std::fs::read(&x).unwrap(), std::fs::read(&y).unwrap());
        assert!(x == y, "{what}: {f:?} differs ({} vs {} bytes)", x.len(), y.len());
    }
}

fn check_identical(scenario: &Path, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let want = tmp.path().join("cli");
    reference(scenario, &want, extra);
    for np in [1, 2, 3] {
        let got = tmp.path().join(format!("np{np}"));
        let mut args = vec!["run", scenario.to_str().unwrap(), "--out", got.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = mpirun(np, &args, &[]);
        assert!(
            out.status.success(),
            "mpirun -np {np}: {:?}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        assert_same_outputs(&want, &got, &format!("{scenario:?} on {np} ranks"));
    }
}

#[test]
fn paper_scenario_is_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    check_identical(Path::new(PAPER), &["--steps", "1500", "-q", "-j", "1"]);
}

#[test]
fn churn_lossy_window_is_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("churn.toml");
    std::fs::write(&scenario, CHURN).unwrap();
    check_identical(&scenario, &["-q", "-j", "1"]);
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The paper scenario with 5,000 agents: 3 chunks, so every rank of 3 owns some.
fn three_chunks(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(PAPER)
        .unwrap()
        .replace("count = 60", "count = 5000");
    assert!(text.contains("count = 5000"));
    let p = dir.join("three.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Every rank owns agents: the separable optimum is solved distributed (each rank its own
/// part of `x*`, the price search's sums combined exactly) and gathered to rank 0 with the
/// final state and the traces; the prices, objective and certificate in `summary.json` and
/// the `optimum` column of `agents.csv` are byte for byte those of `aimd-cli run`.
#[test]
fn distributed_optimum_and_gather_are_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let s = three_chunks(tmp.path());
    // `optimum = "auto"` on tourist costs: the separable price search (summary.json says
    // `"method": "separable"`, compared with aimd-cli's like every field).
    assert!(std::fs::read_to_string(&s).unwrap().contains("optimum = \"auto\""));
    check_identical(&s, &["--steps", "300", "-q", "-j", "1"]);
}

/// Delayed feedback (d = 4): every rank of the untraced D-AIMD run advances blocks of up to
/// 4 steps in one pass over its agents (`Engine::step_block`), ending at the records every 10
/// steps (the S-AIMD run traces agent 42, so it goes one step at a time), and the outputs are
/// still those of `aimd-cli run` byte for byte.
#[test]
fn blocked_delayed_feedback_is_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(three_chunks(tmp.path()))
        .unwrap()
        .replace("delay = 1 ", "delay = 4 ")
        .replace("trace = [42]", "trace = []")
        .replace("algorithm = \"stochastic\"", "algorithm = \"stochastic\"\ntrace = [42]");
    assert!(text.contains("delay = 4") && text.contains("trace = []") && text.contains("trace = [42]"));
    let s = tmp.path().join("delayed.toml");
    std::fs::write(&s, text).unwrap();
    check_identical(&s, &["--steps", "203", "--no-optimum", "-q", "-j", "1"]);
}

/// Moving capacities (a drop, a ramp and a daily profile on top): every rank reads the same
/// schedule, `x*(k)` is solved distributed at every record whose capacities changed, and the
/// outputs (with the capacity columns and summary object) are those of `aimd-cli run` byte for
/// byte.
#[test]
fn moving_capacities_are_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let mut text = std::fs::read_to_string(three_chunks(tmp.path())).unwrap();
    text.push_str(
        "\n[capacity]\nchange = [{ step = 100, scale = 0.7 }]\nramp = [{ from = 150, to = 250, scale = 1.1 }]\n\
         periodic = { period = 60, amplitude = 0.1 }\nband = 0.2\n",
    );
    let s = tmp.path().join("capacity.toml");
    std::fs::write(&s, text).unwrap();
    check_identical(&s, &["--steps", "300", "-q", "-j", "1"]);
}

/// Agents from a terms CSV: every rank streams the file and keeps its own agents' terms
/// (`read_terms_csv_span`), and the results are those of `aimd-cli`, which reads it whole.
#[test]
fn terms_csv_agents_are_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let mut terms = String::from("agent,resource,coef,power\n");
    for i in 0..5000usize {
        for j in 0..3 {
            terms.push_str(&format!("{i},{j},{},2\n", 1.0 + ((i * 7 + j) % 13) as f64 / 5.0));
            if (i + j) % 4 == 0 {
                terms.push_str(&format!("{i},{j},{},{}\n", 0.25 + (i % 3) as f64, [1.5, 3.0][i % 2]));
            }
        }
    }
    std::fs::write(tmp.path().join("terms.csv"), terms).unwrap();
    let text = std::fs::read_to_string(PAPER)
        .unwrap()
        .replace("tourist = { count = 60, seed = 1 }", "csv = \"terms.csv\"");
    assert!(text.contains("csv = \"terms.csv\""));
    let s = tmp.path().join("csv.toml");
    std::fs::write(&s, text).unwrap();
    check_identical(&s, &["--steps", "200", "-q", "-j", "1"]);
}

/// The Parquet tables (`--format parquet`) too: rank 0 writes `agents.parquet` and
/// `traces.parquet` in the same batches of rows as `aimd-cli` while the other ranks' parts
/// and traces arrive (batches span parts).
#[test]
fn parquet_tables_are_bit_identical_on_1_2_3_ranks() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    // Traced agents on every rank of 3 (2,048-agent shards): each trace comes from its owner.
    let text = std::fs::read_to_string(three_chunks(tmp.path()))
        .unwrap()
        .replace("trace = [42]", "trace = [42, 4999, 2100]");
    assert!(text.contains("trace = [42, 4999, 2100]"));
    let s = tmp.path().join("traced.toml");
    std::fs::write(&s, text).unwrap();
    check_identical(&s, &["--steps", "100", "-q", "-j", "1", "--format", "parquet"]);
}

/// Rank 0 failing to write (a directory where `agents.csv` goes) still takes every other
/// rank's part, so the job ends with the write error, within the timeout, and leaves no
/// summary beside a partial table.
#[test]
fn a_write_failure_on_rank_0_ends_the_job() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let s = three_chunks(tmp.path());
    let out = tmp.path().join("out");
    std::fs::create_dir_all(out.join("d-aimd").join("agents.csv").join("in-the-way")).unwrap();
    let args = [
        "run",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "20",
        "-q",
    ];
    let o = mpirun(3, &args, &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write the results of run \"d-aimd\""), "{err}");
    assert!(!out.join("d-aimd").join("summary.json").exists(), "{err}");
}

/// A rank other than 0 holds only its shard, and rank 0 its shard and one other rank's
/// final state at a time while it writes `agents.csv`: at 200,000 agents on 2 ranks (shards
/// of 100,352 and 99,648) rank 0's estimate is about 35.7 MB (its engine, its part of the
/// optimum, the records, and 9.8 MB for the other rank's demand, average, gradient and
/// `x*`), rank 1's about 25.9 MB. Under 30 MB the job fails on rank 0 alone; under 40 MB it
/// runs, where rank 0 gathering the whole population's final state and `x*` (20.8 MB
/// instead of 9.8) would not fit.
#[test]
fn rank_0_holds_one_other_shard_at_a_time() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(PAPER)
        .unwrap()
        .replace("count = 60", "count = 200000");
    let s = tmp.path().join("big.toml");
    std::fs::write(&s, text).unwrap();
    let out = tmp.path().join("out");
    let mut args = vec![
        "run",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "2",
        "-q",
        "--max-memory",
        "40M",
    ];
    let o = mpirun(2, &args, &[]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let lines = std::fs::read_to_string(out.join("d-aimd").join("agents.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(lines, 1 + 200_000 * 3);
    args[8] = "30M";
    let o = mpirun(2, &args, &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // Only some ranks failed, so the failing one names itself (when all fail, rank 0
    // reports the error alone, without a rank).
    assert!(err.contains("error: rank 0 of 2: "), "{err}");
    assert!(!err.contains("rank 1 of 2"), "{err}");
    assert!(err.contains("100352 agents x 3 resources"), "{err}");
    // Each rank draws its own agents' costs only: under a limit below the whole
    // population's draw (96 bytes per agent, 19.2 MB) rank 1 still starts (its half of the
    // draw and its engine fit); drawn whole, every rank would fail reading the scenario.
    args[8] = "18M";
    args.push("--no-optimum");
    let o = mpirun(2, &args, &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("error: rank 0 of 2: "), "{err}");
    assert!(
        !err.contains("rank 1 of 2") && !err.contains("agents.tourist.count"),
        "{err}"
    );
    assert!(err.contains("100352 agents x 3 resources"), "{err}");
}

/// An optimum re-solved as agents come and go is solved distributed too: each rank keeps
/// only its own agents' costs and its own part of `x*` (the price search over all agents
/// with the absent ones masked, chunks of the global numbering, the first price from a
/// sample of the participants gathered from their owners). 100,000 agents on 2 ranks, two
/// of them leaving at step 1 (so the optimum is re-solved for the 99,998 participants at the
/// last record): rank 1's estimate is 16.8 MiB and rank 0's below 17 MiB, so the job fits 18
/// MiB per rank; holding the whole population's `x*` on every rank, as before, adds 4.9 MB
/// (at 32 bytes per agent and resource) to each and does not fit. The output is byte for
/// byte that of `aimd-cli run`.
#[test]
fn a_reoptimised_churn_run_keeps_each_ranks_part() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(PAPER)
        .unwrap()
        .replace("count = 60", "count = 100000")
        .replace(
            "optimum = \"auto\"",
            "optimum = \"auto\"\npopulation = { leave = [{ step = 1, agents = [0, 75000] }] }",
        );
    assert!(text.contains("population = { leave"));
    let s = tmp.path().join("big_churn.toml");
    std::fs::write(&s, text).unwrap();
    let extra = ["--steps", "2", "-q", "--max-memory", "18M"];
    let out = tmp.path().join("out");
    let mut args = vec!["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let o = mpirun(2, &args, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = tmp.path().join("want");
    reference(&s, &want, &["--steps", "2", "-q"]);
    assert_same_outputs(&want, &out, "100,000 agents, churn, 2 ranks");
    let csv = std::fs::read_to_string(out.join("d-aimd").join("agents.csv")).unwrap();
    // The leavers' optimum is 0, the others' positive.
    for row in csv.lines().skip(1).take(6) {
        let f: Vec<&str> = row.split(',').collect();
        let x: f64 = f[5].parse().unwrap();
        assert_eq!(x == 0.0, f[0] == "0", "{row}");
    }
}

#[test]
fn a_panicking_rank_aborts_the_job_naming_it() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let s = three_chunks(tmp.path());
    let out = tmp.path().join("out");
    let o = mpirun(
        3,
        &[
            "run",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--steps",
            "300",
            "-q",
            "-j",
            "1",
        ],
        &[("AIMD_MPI_INJECT_PANIC", "1:40")],
    );
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("rank 1 of 3: internal error"), "{err}");
    assert!(err.contains("injected failure"), "{err}");
    // No summary: the job did not complete.
    assert!(!out.join("d-aimd").join("summary.json").exists());
}

#[test]
fn bad_input_on_one_rank_ends_the_job_naming_it() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let s = three_chunks(tmp.path());
    let out = tmp.path().join("out");
    let (s, out) = (s.to_str().unwrap(), out.to_str().unwrap());
    let missing = tmp.path().join("missing.toml");
    // MPMD: ranks 0 and 2 read the scenario, rank 1 a file that does not exist.
    let o = mpirun_mpmd(&[
        (2, vec!["run", s, "--out", out, "-q"]),
        (1, vec!["run", missing.to_str().unwrap(), "--out", out, "-q"]),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("rank 2 of 3"), "{err}");
    assert!(err.contains("missing.toml"), "{err}");
    assert!(err.contains("failed on rank 2 of 3"), "{err}");
    // A memory limit only one rank's engine fits under: the per-shard check refuses on that
    // rank, the others stop with it.
    let o = mpirun_mpmd(&[
        (1, vec!["run", s, "--out", out, "-q"]),
        (1, vec!["run", s, "--out", out, "-q", "--max-memory", "64K"]),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("rank 1 of 2"), "{err}");
    assert!(err.contains("64K") || err.contains("65536"), "{err}");
    // Different arguments on different ranks are refused, not run.
    let o = mpirun_mpmd(&[
        (1, vec!["run", s, "--out", out, "-q", "--steps", "10"]),
        (1, vec!["run", s, "--out", out, "-q", "--steps", "11"]),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("different arguments"), "{err}");
    assert!(!Path::new(out).join("d-aimd").join("summary.json").exists());
}

/// `mpirun -np A bin args : -np B bin args ...`.
fn mpirun_mpmd(parts: &[(usize, Vec<&str>)]) -> Output {
    let mut cmd = Command::new("mpirun");
    cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        .env("OMPI_MCA_mpi_yield_when_idle", "1");
    for (k, (np, args)) in parts.iter().enumerate() {
        if k > 0 {
            cmd.arg(":");
        }
        cmd.args(["-np", &np.to_string(), BIN]).args(args);
    }
    run_with_timeout(cmd)
}

/// SIGTERM to `mpirun` (a batch system's time limit) reaches every rank: they stop at the
/// same step and rank 0 writes what was computed with `"complete": false`. Open MPI kills
/// the ranks 1 s after forwarding the signal unless `odls_base_sigkill_timeout` gives them
/// longer (docs/scale-out.md); mpirun then waits that long before it exits.
#[test]
fn sigterm_writes_partial_results() {
    let _one = one_job();
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(three_chunks(tmp.path()))
        .unwrap()
        .replace("record_every = 10 ", "record_every = 100000 ")
        .replace("trace = [42]", "trace = []");
    assert!(text.contains("record_every = 100000") && text.contains("trace = []"));
    let s = tmp.path().join("long.toml");
    std::fs::write(&s, text).unwrap();
    let out = tmp.path().join("out");
    let mut cmd = Command::new("mpirun");
    cmd.args(["-np", "2"])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        .env("OMPI_MCA_mpi_yield_when_idle", "1")
        .env("OMPI_MCA_odls_base_sigkill_timeout", "5")
        .arg(BIN)
        .args([
            "run",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
            "-j",
            "1",
        ])
        .args(["--steps", "10000000", "--no-optimum"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let child = cmd.spawn().expect("mpirun");
    let pid = child.id().to_string();
    // The run has started once its output directory exists; then let it take some steps.
    let start = Instant::now();
    while !out.join("d-aimd").exists() {
        assert!(start.elapsed() < TIMEOUT, "the job did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let mut child = child;
    let deadline = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            deadline.elapsed() < TIMEOUT,
            "the job did not end after SIGTERM (a hang)"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let err = stderr(&child.wait_with_output().unwrap());
    assert!(!status.success(), "{err}");
    // Each rank says it stopped, naming itself (not aimd-cli).
    assert!(err.contains("aimd-mpi: rank 1 of 2: SIGTERM received"), "{err}");
    assert!(!err.contains("aimd-cli:"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("d-aimd").join("summary.json")).expect(&err)).unwrap();
    assert_eq!(summary["complete"], serde_json::Value::Bool(false), "{summary}");
    let steps = summary["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 10_000_000, "{steps}");
    assert!(out.join("d-aimd").join("agents.csv").exists());
    // The second run never started.
    assert!(!out.join("s-aimd").join("summary.json").exists());
}
