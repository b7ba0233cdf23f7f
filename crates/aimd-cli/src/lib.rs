//! `aimd-cli`: TOML scenarios in, CSV and JSON out.
//!
//! Commands: `run`, `optimum`, `validate`, `init`. The scenario format and the output layout
//! are documented in `docs/cli.md` and in `aimd-cli --help`.
//!
//! A library as well as a binary so that one entry point, [`main_from_args`], serves both the
//! `aimd-cli` executable and the Python package's console script (`aimd`, `python -m aimd`):
//! the same parser, commands, messages and exit statuses from the same code.

mod cluster;
mod commands;
#[cfg(feature = "live")]
mod live;
mod output;
#[cfg(feature = "parquet")]
mod parquet_out;
mod progress;
mod run_dir;
mod staged;
mod table;

use aimd_core::bounded;
use aimd_core::optimum::solve;
use aimd_core::{
    AimdError, MemoryLimit, NamedRun, OptimumMethod, RunResult, ScenarioFile, Simulation, example_scenario,
};
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
pub use cluster::{Cluster, MAX_CONIC_AGENTS};
use output::AgentPart;
use progress::{Mode, Progress};
use run_dir::{Tables, write_run};
use std::borrow::Cow;
use std::collections::HashMap;
use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

const FORMAT_HELP: &str = "\
SCENARIO FILE (TOML; unknown keys are errors; full reference in docs/cli.md)
  [[resources]]            one table per resource, in the agents' resource order
    name = \"RAM\"           unique, non-empty; names the resource in every output file
    capacity = 32          C_j > 0
    alpha = 0.025          additive increase > 0
    beta = 0.7             multiplicative decrease in [0, 1)
    gamma_norm = 0.0111..  Gamma_j > 0 (alias: Gamma); TOML has no expressions, write 1/90
                           as 0.011111111111111112
    threshold = 1.0        optional, gamma_j in (0, 1]: events when demand > threshold*capacity
  [agents]                 exactly one of:
    tourist = { count = 60, seed = 1 }   the paper's random costs (3 resources); seed default 0
    csv = \"agents.csv\"     terms agent,resource,coef,power (c*x^p), relative to the scenario file
  [defaults]               optional; any run key except name, inherited by every run
  [[runs]]                 zero or more (none: one run from [defaults])
    name = \"d-aimd\"        output directory; default: the algorithm's name; [A-Za-z0-9._-]
    algorithm = \"deterministic\"  or \"stochastic\" (S-AIMD) or \"classic\"; default deterministic
    steps = 30000          >= 1, default 10000
    seed = 0               seed of S-AIMD's draws, default 0
    delay = 1              feedback delay in steps, 0..=1000000, default 1 (the paper's)
    record_every = 30      >= 1, default max(1, steps/1000); the last step is always recorded
    trace = [42]           agents (0-based) whose every step goes to traces.csv, default []
    optimum = true         true (= \"auto\"), false, \"auto\", \"clarabel\", \"separable\" or \"dual\"; default true

  [sweep]                  optional, instead of [[runs]]: many runs of [defaults], in parallel
    grid = { threshold = [1.0, 0.99, 0.98], delay = [1, 2] }   every combination, first key
                           slowest; or points = [{ threshold = 1.0, delay = 2 }, ...]
    seeds = 1000           seeds 0..1000 (or a list [1, 2, 3]), innermost
    settings: seed steps delay record_every algorithm loss_rate threshold alpha beta
    gamma_norm (the last four on every resource, or one: threshold.RAM)

OUTPUT, per run, in DIR/<run name>/ (DIR defaults to out/<scenario file stem>); with
--format parquet the tables are .parquet files with the same columns
  summary.json     run, algorithm, steps, requested_steps, complete, agents, resources, events,
                   lambda_clamped, bits_lost, wall_seconds, config, optimum {status, success,
                   kkt, objective, method, prices, ...} or null (status \"inaccurate\": x* only
                   good to its KKT residuals, also marked under the run's table row), final
                   {step, mean_rel_distance[], max_abs_distance[], cost_ratio,
                   derivative_spread[], sum_average[], total_demand[], cost_average}
  timeseries.csv   one row per recorded step and resource: step,resource,total_demand,events,
                   sum_average,grad_min,grad_max,grad_mean,grad_std,grad_spread,
                   mean_rel_distance,max_abs_distance,cost_ratio,lambda_clamped,cost_average,
                   cost_demand,threshold (distance columns empty without an optimum; costs repeat
                   per resource; threshold is gamma_j(k), moving under the integral controller)
  agents.csv       agent,resource,demand,average,gradient,optimum at the last step
  traces.csv       step,agent,resource,demand,average,gradient (only when agents are traced)
  A sweep writes DIR/sweep.csv (run, the swept settings, then the timeseries columns; one row
  per run, recorded step and resource) and DIR/sweep.json (settings, runs, complete, optimum).
  Numbers read back exactly (shortest round-trip); NaN/inf are never written (empty cell or
  null). Resources are named by their scenario name. Each file is written to a temporary
  .aimd-*.tmp and renamed into place once all of the run's files are written: the old
  summary.json (sweep.json) goes first and the new one comes last, so a summary describes
  exactly the files beside it, and a directory without one holds no complete result. A run
  that cannot write (a full disk, a file-size limit) or is stopped while writing leaves the
  earlier results as they were and no .aimd-*.tmp file; only SIGKILL can leave one, which the
  next run into the directory removes.

MEMORY
  Every size taken from the input (agents, window, traces, records, random churn, CSV files)
  is estimated before it is allocated; a run that would not fit is refused with exit status 2,
  naming the key, the bytes needed and the limit: --max-memory SIZE (e.g. 512M, 8G), by
  default the memory available on this machine (MemAvailable, or the cgroup's limit).

PROGRESS
  On a terminal a bar; otherwise (a log, a pipe) a plain line every 5 seconds
  (AIMD_PROGRESS_INTERVAL=SECONDS to change it); nothing with --quiet.

SIGNALS
  SIGINT (Ctrl-C), SIGTERM and SIGHUP stop the run at the next step; what was computed is
  written with \"complete\": false. A second signal removes the temporary files and exits at
  once without writing. SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM and SIGXCPU remove them too, then
  end the process as they would. A file-size limit (ulimit -f) is a write error, not SIGXFSZ.

EXIT STATUS
  0 success, 1 a failure during a run (solver, non-finite values, writing: a full disk, a
  file-size limit, a read-only directory; the message names the file), 2 bad input
  (arguments, scenario file, agents CSV, sizes beyond the memory limit), 128 + the signal's
  number when stopped by one: 130 SIGINT, 143 SIGTERM, 129 SIGHUP (partial results written
  with \"complete\": false).";

/// Distributed multi-resource allocation by AIMD: TOML scenarios in, CSV and JSON out.
#[derive(Parser, Debug)]
#[command(
    name = "aimd-cli",
    version,
    about,
    long_about = "Distributed multi-resource allocation by additive increase, multiplicative decrease \
                  (D-AIMD, S-AIMD, classic AIMD; Alam, Shorten, Wirth, Yu 2018).\n\n\
                  Start with `aimd-cli init scenario.toml`, edit it, check it with `aimd-cli validate`, \
                  then `aimd-cli run scenario.toml`.",
    after_help = "See `aimd-cli --help` for the scenario format, the output layout and exit statuses.",
    after_long_help = FORMAT_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run every run of a scenario, write the results and print a summary table.
    #[command(after_long_help = FORMAT_HELP)]
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output directory [default: out/<scenario file stem>].
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Override the number of steps of every run.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        steps: Option<u64>,
        /// Override the seed of every run (S-AIMD's draws; the agents' seed is the file's).
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads per run [default: all cores].
        #[arg(long, short = 'j', value_parser = clap::value_parser!(u64).range(1..=4096))]
        threads: Option<u64>,
        /// Do not compute the reference optimum (no distance metrics), whatever the file says.
        #[arg(long)]
        no_optimum: bool,
        /// Format of the tables (agents, timeseries, traces, sweep).
        #[arg(long, value_enum, default_value_t = Format::Csv)]
        format: Format,
        /// Print the summary as JSON on standard output instead of a table.
        #[arg(long)]
        json: bool,
        /// No progress and no table (`--json` still prints its document).
        #[arg(long, short)]
        quiet: bool,
        /// Memory the run may take: bytes or a number with K, M, G, T (powers of 1024), e.g.
        /// 512M, 8G [default: the memory available on this machine].
        #[arg(long, value_name = "SIZE")]
        max_memory: Option<String>,
    },
    /// Compute the reference optimum alone and print its prices per resource.
    Optimum {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Solution method.
        #[arg(long, value_enum, default_value_t = Method::Auto)]
        method: Method,
        /// Write x* to this CSV (agent,resource,optimum).
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Print the optimum as JSON (every field of the solver's result but x*, and each run's
        /// predicted events) instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Check everything `run` would check, run nothing.
    Validate {
        /// The scenario file (TOML), or `-` for standard input (as `init -` writes it).
        scenario: PathBuf,
        /// Memory a run may take, as for `run` [default: the memory available on this machine].
        #[arg(long, value_name = "SIZE")]
        max_memory: Option<String>,
    },
    #[cfg(feature = "live")]
    #[command(flatten)]
    Live(live::LiveCommand),
    /// Write a commented example scenario (the paper's experiment) to start from.
    Init {
        /// Where to write it (`-` for standard output).
        #[arg(default_value = "scenario.toml")]
        file: PathBuf,
        /// Overwrite an existing file.
        #[arg(long)]
        force: bool,
    },
}

/// Format of the output tables.
#[derive(Copy, Clone, Debug, PartialEq, ValueEnum)]
pub enum Format {
    /// Comma-separated values.
    Csv,
    /// Apache Parquet (typed columns, snappy-compressed), read by pandas, polars, pyarrow.
    Parquet,
}

impl Format {
    /// The file extension.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
        }
    }

    /// Whether this build writes the format: Parquet needs the `parquet` cargo feature
    /// (arrow and parquet are most of a fresh build's time, so the default build leaves them
    /// out; the Python wheel and `cargo install aimd-cli --features parquet` have them).
    pub fn built(self) -> bool {
        self == Format::Csv || cfg!(feature = "parquet")
    }

    /// Bad input (exit status 2) when this build does not write the format, before any run.
    fn check_built(self) -> Result<(), Failure> {
        if self.built() {
            return Ok(());
        }
        Err(Failure::Input(format!(
            "--format {}: this aimd-cli was built without Parquet output (the `parquet` cargo feature); \
             rebuild it with `cargo build --release -p aimd-cli --features parquet` (or `cargo install \
             aimd-cli --features parquet`), or use --format csv",
            self.ext()
        )))
    }
}

/// What a table writer of a format that this build lacks returns (the run's arguments are
/// checked first, so a run never gets here).
#[cfg(not(feature = "parquet"))]
fn not_built(format: Format) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        format!("this aimd-cli was built without {} output", format.ext()),
    )
}

#[derive(Copy, Clone, Debug, ValueEnum)]
enum Method {
    /// Separable price search for separable costs, dual decomposition (clarabel if it does not certify) for coupled quadratics.
    Auto,
    /// Conic program solved by clarabel.
    Clarabel,
    /// Exact separable price search.
    Separable,
    /// Dual decomposition over agents (coupled quadratic costs).
    Dual,
}

impl From<Method> for OptimumMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Auto => OptimumMethod::Auto,
            Method::Clarabel => OptimumMethod::Clarabel,
            Method::Separable => OptimumMethod::Separable,
            Method::Dual => OptimumMethod::Dual,
        }
    }
}

/// How a command ended, other than success.
#[derive(Debug)]
enum Failure {
    /// Bad input: exit status 2.
    Input(String),
    /// A failure during a run: exit status 1.
    Run(String),
    /// Stopped by SIGINT (Ctrl-C), SIGTERM or SIGHUP: exit status 128 + the signal's number.
    Interrupted,
    /// A sharded job stopped because another rank failed, which reported it: this exit
    /// status, no message.
    Quiet(u8),
}

impl Failure {
    /// The exit status.
    fn status(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Run(_) => 1,
            Failure::Interrupted => progress::interrupted_status(),
            Failure::Quiet(s) => *s,
        }
    }

    /// The failure as one rank of `size` reports it.
    fn on_rank(self, rank: usize, size: usize) -> Self {
        match self {
            Failure::Input(m) => Failure::Input(format!("rank {rank} of {size}: {m}")),
            Failure::Run(m) => Failure::Run(format!("rank {rank} of {size}: {m}")),
            other => other,
        }
    }

    fn from_core(e: AimdError) -> Self {
        if e.is_input_error() {
            Failure::Input(e.to_string())
        } else {
            Failure::Run(e.to_string())
        }
    }
}

/// Installs the panic hook of the command line: a panic is reported as an internal error
/// (the exit status is then 1, see [`main_from_args`]). Call it once, from a process that
/// runs the command line and nothing else.
pub fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        eprintln!("aimd-cli: internal error: {info}\nThis is a bug; please report it with the scenario file.");
    }));
}

/// Runs the command line on `args` (the program name first, as in `std::env::args_os`) and
/// returns the exit status: 0 success (also `--help` and `--version`), 1 a failure during a
/// run, 2 bad input or bad arguments, 128 + the signal's number when stopped by SIGINT (130),
/// SIGTERM (143) or SIGHUP (129). Never panics: a panic inside a command is caught and
/// reported as status 1. Installs the handler of those signals for `run`.
pub fn main_from_args<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let status = dispatch(args, None);
    // Whoever embeds this (the Python console script) may not flush Rust's stdout at exit.
    let _ = std::io::stdout().flush();
    status
}

/// [`main_from_args`] as one rank of a sharded job (the `aimd-mpi` binary): `run` runs this
/// rank's shard of every run and rank 0 writes the results, byte for byte what `aimd-cli run`
/// writes (wall times aside); the other commands are refused (use `aimd-cli`). Every rank of
/// the job must call it with the same arguments; a rank that fails before the others (bad
/// arguments, a scenario file it cannot read, its memory limit) makes all of them stop with
/// a non-zero status, rank 0 naming the failing ranks.
pub fn main_sharded<I, T>(args: I, cluster: Cluster) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    progress::set_program(format!("aimd-mpi: rank {} of {}", cluster.rank, cluster.size));
    let status = dispatch(args, Some(&cluster));
    let _ = std::io::stdout().flush();
    status
}

fn dispatch<I, T>(args: I, cluster: Option<&Cluster>) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    // Before anything is written: a file-size limit is then an error that names the file.
    progress::catch_file_size_signal();
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let parsed = command(cluster)
        .try_get_matches_from(&args)
        .and_then(|m| Cli::from_arg_matches(&m));
    if let Some(c) = cluster
        && let Some(status) = agree_on_arguments(c, &parsed)
    {
        return status;
    }
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0, usage errors to stderr with 2.
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(2);
        }
    };
    let argv: Vec<&[u8]> = args.iter().skip(1).map(|a| a.as_encoded_bytes()).collect();
    let argv = cluster::fingerprint(&argv);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        execute(cli.command, cluster, argv)
    }));
    match outcome {
        Ok(Ok(())) => 0,
        Ok(Err(Failure::Input(msg))) => {
            error_line(&format!("error: {msg}"));
            2
        }
        Ok(Err(Failure::Run(msg))) => {
            error_line(&format!("error: {msg}"));
            1
        }
        Ok(Err(Failure::Interrupted)) => progress::interrupted_status(),
        Ok(Err(Failure::Quiet(status))) => status,
        Err(_) => 1,
    }
}

/// The parser: `aimd-cli`'s, named and described as `aimd-mpi` for a sharded job.
fn command(cluster: Option<&Cluster>) -> clap::Command {
    match cluster {
        None => Cli::command(),
        Some(_) => Cli::command()
            .name("aimd-mpi")
            .bin_name("aimd-mpi")
            .about("aimd-cli's `run` sharded over MPI ranks: mpirun -np N aimd-mpi run scenario.toml --out DIR")
            .long_about(
                "aimd-cli's `run` sharded over MPI ranks, bit-identical to `aimd-cli run` on any number of \
                 ranks (wall times aside): mpirun -np N aimd-mpi run scenario.toml --out DIR. The same \
                 arguments, scenario format and output layout as `aimd-cli run` (below); rank 0 writes the \
                 results. See docs/scale-out.md.",
            ),
    }
}

/// Every rank of a sharded job parses; all go on only if all parsed them (whether all have
/// the same arguments is checked with the scenario, so that a file one rank cannot read is
/// named as such). Returns the exit status of a rank that stops here.
fn agree_on_arguments(c: &Cluster, parsed: &Result<Cli, clap::Error>) -> Option<u8> {
    let verdict = match parsed {
        Ok(Cli {
            command: Command::Run { .. },
        }) => Ok(()),
        Ok(_) => Err(Failure::Input(
            "aimd-mpi runs `run` only; use aimd-cli for optimum, validate and init".into(),
        )),
        // Help and version: rank 0 prints them.
        Err(e) if e.exit_code() == 0 => Ok(()),
        Err(e) => {
            let text = e.render().to_string();
            Err(Failure::Input(
                text.trim_start_matches("error: ").trim_end().to_string(),
            ))
        }
    };
    match c.agree("reading the arguments", verdict, 0) {
        Ok(()) if parsed.is_err() && !c.is_root() => Some(0),
        Ok(()) => None,
        Err(Failure::Input(m) | Failure::Run(m)) => {
            error_line(&format!("error: {m}"));
            Some(2)
        }
        Err(other) => Some(other.status()),
    }
}

/// Carries out one parsed command (`argv`: the command line's fingerprint).
fn execute(command: Command, cluster: Option<&Cluster>, argv: u64) -> Result<(), Failure> {
    match command {
        Command::Run {
            scenario,
            out,
            steps,
            seed,
            threads,
            no_optimum,
            format,
            json,
            quiet,
            max_memory,
        } => with_limit(max_memory.as_deref(), || {
            run(
                &RunArgs {
                    scenario,
                    out,
                    steps,
                    seed,
                    threads: threads.map(|t| t as usize),
                    no_optimum,
                    format,
                    json,
                    quiet,
                    argv,
                },
                cluster,
            )
        }),
        Command::Optimum {
            scenario,
            method,
            out,
            json,
        } => optimum(&scenario, method.into(), out.as_deref(), json),
        Command::Validate { scenario, max_memory } => with_limit(max_memory.as_deref(), || validate(&scenario)),
        Command::Init { file, force } => init(&file, force),
        #[cfg(feature = "live")]
        Command::Live(c) => live::execute(c),
    }
}

/// Writes one line to stderr in one write, so that the lines of the ranks of a sharded job
/// (their stderr merged by `mpirun`) do not interleave.
pub(crate) fn error_line(line: &str) {
    let _ = std::io::stderr().write_all(format!("{line}\n").as_bytes());
}

/// Runs `f` under the memory limit `--max-memory` gives (default: the machine's available memory).
fn with_limit(max_memory: Option<&str>, f: impl FnOnce() -> Result<(), Failure>) -> Result<(), Failure> {
    match max_memory {
        None => f(),
        Some(text) => MemoryLimit::parse("--max-memory", text)
            .map_err(Failure::from_core)?
            .scope(f),
    }
}

/// Loads a scenario file (`-`: standard input, an agents CSV then relative to the current
/// directory); errors name the file.
fn load(path: &Path) -> Result<ScenarioFile, Failure> {
    load_window(path, None)
}

/// The scenario as a rank of a sharded job needs it: holding its own agents' costs only
/// (drawn or read for them alone, `ScenarioFile::from_path_window`) when every run can do
/// with them, which is when each run's optimum is off or the separable price search (solved
/// distributed, also when it is re-solved for the participants as agents come and go);
/// otherwise (the conic or dual method, a sweep, standard input) every agent's.
fn load_for(path: &Path, args: &RunArgs, cluster: Option<&Cluster>) -> Result<ScenarioFile, Failure> {
    let Some(c) = cluster.filter(|_| path.as_os_str() != "-") else {
        return load(path);
    };
    let window = |n: usize| c.agents(n);
    let file = load_window(path, Some(&window))?;
    let separable = file.scenario.agents().cost().as_separable().is_some();
    let suffices = file.sweep.is_none()
        && file.runs.iter().all(|r| {
            let method = if args.no_optimum { None } else { r.config.optimum };
            match method {
                None => true,
                Some(OptimumMethod::Auto | OptimumMethod::Separable) => separable,
                Some(_) => false,
            }
        });
    if suffices { Ok(file) } else { load(path) }
}

/// [`load`], holding a window of the agents' costs when `window` is given.
fn load_window(path: &Path, window: Option<&dyn Fn(usize) -> std::ops::Range<usize>>) -> Result<ScenarioFile, Failure> {
    let parsed = if path.as_os_str() == "-" {
        let mut text = String::new();
        let max = bounded::max_scenario_bytes();
        std::io::Read::read_to_string(&mut bounded::Bounded::new(std::io::stdin(), max, usize::MAX), &mut text)
            .map_err(|e| match bounded::exceeded(&e) {
                Some(why) => Failure::Input(format!("standard input: {why}: expected a scenario file")),
                None => Failure::Input(format!("cannot read the scenario from standard input: {e}")),
            })?;
        ScenarioFile::from_toml_str(&text, Path::new("."), "<stdin>")
    } else {
        ScenarioFile::from_path_window(path, window)
    };
    parsed.map_err(|e| {
        let origin = shown(path);
        let msg = e.to_string();
        let msg = if msg.contains(&origin) {
            msg
        } else {
            format!("{origin}: {msg}")
        };
        if e.is_input_error() {
            Failure::Input(msg)
        } else {
            Failure::Run(msg)
        }
    })
}

#[derive(Clone)]
struct RunArgs {
    scenario: PathBuf,
    out: Option<PathBuf>,
    steps: Option<u64>,
    seed: Option<u64>,
    threads: Option<usize>,
    no_optimum: bool,
    format: Format,
    json: bool,
    quiet: bool,
    /// A fingerprint of the command line (a sharded job checks that every rank has the same).
    argv: u64,
}

/// The runs of a file with the command line's overrides, each checked by the core.
fn prepare(
    file: &ScenarioFile,
    args: &RunArgs,
    cluster: Option<&Cluster>,
) -> Result<Vec<(NamedRun, Simulation)>, Failure> {
    file.runs
        .iter()
        .map(|run| {
            let mut c = run.config.clone();
            if let Some(s) = args.steps {
                c.steps = s;
            }
            if let Some(s) = args.seed {
                c.seed = s;
            }
            if args.threads.is_some() {
                c.threads = args.threads;
            }
            if args.no_optimum {
                c.optimum = None;
            }
            let sim = match cluster {
                None => Simulation::new(file.scenario.clone(), c.clone()),
                Some(cl) => Simulation::new_shard(file.scenario.clone(), c.clone(), cl.shard(file.scenario.n_agents())),
            };
            let sim = sim.map_err(|e| {
                let e = e.renamed(|name| match name {
                    "steps" | "threads" | "seed" => format!("--{name}"),
                    "agents" => "agents".to_string(),
                    other => format!("runs[{}].{other}", run.name),
                });
                Failure::from_core(e)
            })?;
            let run = NamedRun {
                name: run.name.clone(),
                config: c,
            };
            Ok((run, sim))
        })
        .collect()
}

/// A sharded job solves a conic optimum whole on every rank: refused past a size.
fn check_conic_size(file: &ScenarioFile, configs: &[NamedRun]) -> Result<(), Failure> {
    let n = file.scenario.n_agents();
    let conic = |m: OptimumMethod| {
        m == OptimumMethod::Clarabel
            || (m == OptimumMethod::Auto && file.scenario.agents().cost().as_separable().is_none())
    };
    match configs.iter().find(|r| r.config.optimum.is_some_and(conic)) {
        Some(r) if n > MAX_CONIC_AGENTS => Err(Failure::Input(format!(
            "runs[{}].optimum: the conic method (clarabel) is solved whole on every rank, which aimd-mpi allows \
             up to {MAX_CONIC_AGENTS} agents, not {n}: use optimum = \"separable\" for separable costs, or \
             optimum = false (or --no-optimum)",
            r.name
        ))),
        _ => Ok(()),
    }
}

fn run(args: &RunArgs, cluster: Option<&Cluster>) -> Result<(), Failure> {
    args.format.check_built()?;
    progress::install_signal_handler();
    // In a sharded job rank 0 alone reports; every other rank is quiet.
    let follower;
    let args = match cluster {
        Some(c) if !c.is_root() => {
            follower = RunArgs {
                quiet: true,
                json: false,
                ..args.clone()
            };
            &follower
        }
        _ => args,
    };
    let (file, prepared) = load_runs(args, cluster)?;
    let (configs, sims): (Vec<NamedRun>, Vec<Simulation>) = prepared.into_iter().unzip();
    let out_dir = out_dir(args);
    if let Some(spec) = &file.sweep {
        return commands::run::sweep::run_sweep(args, &file, spec, configs[0].config.clone(), &out_dir);
    }
    let job = Job {
        args,
        cluster,
        root: cluster.is_none_or(Cluster::is_root),
        file: &file,
        out_dir: &out_dir,
        mode: Mode::pick(args.quiet),
    };
    let made = configs.iter().filter(|_| job.root).try_for_each(|run| {
        let dir = out_dir.join(&run.name);
        create_out_dir(&dir)?;
        // What a run killed while writing left behind.
        staged::remove_stale_temporaries(&dir);
        Ok(())
    });
    job.agreed("creating the output directories", made)?;
    job.announce(configs.len());
    let optima = job.solve_optima(&configs)?;
    let mut table = table::Table::new(args.json);
    let mut failures = Vec::new();
    for (run, sim) in configs.iter().zip(sims) {
        if job.interrupted() {
            break;
        }
        job.run_one(run, sim, &optima, &mut table, &mut failures)?;
    }
    if job.root {
        table.finish();
    }
    if job.interrupted() {
        return Err(Failure::Interrupted);
    }
    if !failures.is_empty() {
        let msg = format!(
            "{} of {} runs failed: {}",
            failures.len(),
            configs.len(),
            failures.join(", ")
        );
        return Err(if job.root { Failure::Run(msg) } else { Failure::Quiet(1) });
    }
    Ok(())
}

/// Loads the scenario file and prepares its runs; in a sharded job every rank must have
/// read the same file with the same arguments, and all go on only if all did.
fn load_runs(
    args: &RunArgs,
    cluster: Option<&Cluster>,
) -> Result<(ScenarioFile, Vec<(NamedRun, Simulation)>), Failure> {
    let loaded = load_for(&args.scenario, args, cluster).and_then(|file| {
        let prepared = prepare(&file, args, cluster)?;
        if cluster.is_some() {
            if file.sweep.is_some() {
                return Err(Failure::Input(
                    "aimd-mpi runs [[runs]], not a [sweep]: run sweeps with aimd-cli".into(),
                ));
            }
            let configs: Vec<NamedRun> = prepared.iter().map(|(r, _)| r.clone()).collect();
            check_conic_size(&file, &configs)?;
        }
        Ok((file, prepared))
    });
    match cluster {
        None => loaded,
        Some(c) => {
            // The scenario's text is part of the agreement: every rank must read the same.
            let text = std::fs::read(&args.scenario).unwrap_or_default();
            c.agree(
                "reading the scenario",
                loaded,
                cluster::fingerprint(&[&text, &args.argv.to_le_bytes()]),
            )
        }
    }
}

/// `--out`, or `out/<the scenario file's stem>` (`out/stdin` for a scenario on standard input).
fn out_dir(args: &RunArgs) -> PathBuf {
    match &args.out {
        Some(d) => d.clone(),
        None if args.scenario.as_os_str() == "-" => Path::new("out").join("stdin"),
        None => {
            let stem = args
                .scenario
                .file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy());
            Path::new("out").join(stem.as_ref())
        }
    }
}

/// The runs of one `run` command: what every stage of it needs to know.
struct Job<'a> {
    args: &'a RunArgs,
    cluster: Option<&'a Cluster>,
    /// Whether this process reports and writes (always, unless a rank other than 0).
    root: bool,
    file: &'a ScenarioFile,
    out_dir: &'a Path,
    /// How each run reports its progress.
    mode: Mode,
}

impl Job<'_> {
    /// Every stage that can fail on one rank only ends with all ranks agreeing.
    fn agreed<T>(&self, stage: &str, r: Result<T, Failure>) -> Result<T, Failure> {
        match self.cluster {
            None => r,
            Some(c) => c.agree(stage, r, 0),
        }
    }

    /// Whether a signal asked to stop (on any rank).
    fn interrupted(&self) -> bool {
        match self.cluster {
            None => progress::interrupted(),
            Some(c) => c.any(progress::interrupted()),
        }
    }

    fn say(&self, msg: &str) {
        if !self.args.quiet {
            eprintln!("{msg}");
        }
    }

    /// The line that says what is about to run.
    fn announce(&self, runs: usize) {
        let scenario = &self.file.scenario;
        self.say(&format!(
            "{}: {} agents, {} resources ({}), {} run(s) -> {}{}",
            shown(&self.args.scenario),
            scenario.n_agents(),
            scenario.n_resources(),
            scenario
                .resources()
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            runs,
            self.out_dir.display(),
            self.cluster
                .map_or(String::new(), |c| format!(", sharded over {} ranks", c.size))
        ));
    }

    /// One optimum per method, shared by every run that asks for it (in a sharded job every
    /// rank solves it: the same bits everywhere, and the records need it on every shard).
    fn solve_optima(&self, configs: &[NamedRun]) -> Result<HashMap<OptimumMethod, Arc<aimd_core::Optimum>>, Failure> {
        let mut optima = HashMap::new();
        for run in configs {
            let Some(method) = run.config.optimum else { continue };
            if optima.contains_key(&method) {
                continue;
            }
            self.say(&format!(
                "computing the reference optimum ({})...",
                output::method_name(method)
            ));
            let shard = self.cluster.map(|c| c.shard(self.file.scenario.n_agents()));
            let o = solve_reported(self.file, method, &|m: &str| self.say(m), self.root, shard.as_ref());
            let o = self.agreed("solving the reference optimum", o)?;
            optima.insert(method, Arc::new(o));
            if self.interrupted() {
                return Err(Failure::Interrupted);
            }
        }
        Ok(optima)
    }

    /// Carries out one run and writes its results; a run that fails is reported and named
    /// in `failures`, a failure to write ends the command.
    fn run_one(
        &self,
        run: &NamedRun,
        sim: Simulation,
        optima: &HashMap<OptimumMethod, Arc<aimd_core::Optimum>>,
        table: &mut table::Table,
        failures: &mut Vec<String>,
    ) -> Result<(), Failure> {
        let sim = match run.config.optimum.and_then(|m| optima.get(&m)) {
            Some(o) => sim.with_optimum(o.clone()),
            None => sim,
        };
        let started = Instant::now();
        let mut observer = Progress::new(&run.name, self.mode);
        let result = sim.run(&mut observer);
        observer.finish();
        let result = match self.cluster {
            None => result.map(|r| (r, None)),
            Some(c) => {
                // Errors inside the steps are agreed by the engine; one at the very end
                // (the final gradients) is not.
                let mut flag = [i64::from(result.is_err())];
                c.group.sum_i64(&mut flag);
                match result {
                    Ok(_) if flag[0] > 0 => Err(AimdError::input(
                        "shard",
                        "another rank's run failed; its error ends the run",
                    )),
                    Ok(r) => Ok(c.finish(r, &run.config.trace, &self.file.scenario)),
                    Err(e) => Err(e),
                }
                .map(|(r, spread)| (r, Some(spread)))
            }
        };
        let (result, spread) = match result {
            Ok(r) => r,
            Err(e) => {
                let who = self
                    .cluster
                    .map_or(String::new(), |c| format!("rank {} of {}: ", c.rank, c.size));
                error_line(&format!("error: {who}run {:?} failed: {e}", run.name));
                failures.push(run.name.clone());
                return Ok(());
            }
        };
        let dir = self.out_dir.join(&run.name);
        // The error names the file (and the earlier results in `dir` are as they were).
        let written = self
            .write(&dir, run, &result, spread.as_ref())
            .map_err(|e| Failure::Run(format!("cannot write the results of run {:?}: {e}", run.name)));
        self.agreed("writing the results", written)?;
        let total = started.elapsed().as_secs_f64();
        if !self.args.quiet || self.args.json {
            table.row(run, &result, total, &dir);
        }
        if !result.complete && self.root {
            eprintln!(
                "run {:?} interrupted at step {} of {}: results written to {} with \"complete\": false",
                run.name,
                result.steps,
                result.requested_steps,
                dir.display()
            );
        }
        Ok(())
    }
}

impl Job<'_> {
    /// Writes a run's results (rank 0 of a sharded job, from the parts every other rank
    /// sends it in turn; the other ranks send theirs and write nothing).
    fn write(
        &self,
        dir: &Path,
        run: &NamedRun,
        r: &RunResult,
        spread: Option<&cluster::Spread>,
    ) -> std::io::Result<()> {
        let (scenario, format) = (&self.args.scenario, self.args.format);
        match (self.cluster, spread) {
            (Some(c), Some(spread)) if c.is_root() => {
                let (mut traces, mut agents) = (c.trace_parts(r, spread), c.agent_parts(r, spread));
                let tables = Tables {
                    traces: (&mut traces, spread.traced.len()),
                    agents: &mut agents,
                    caveats: spread.caveats.as_deref(),
                };
                let written = write_run(dir, scenario, self.file, run, r, format, tables);
                // Every trace and part not written (after a failure) is still taken, in
                // order: its rank waits for it.
                traces.for_each(drop);
                agents.for_each(drop);
                written
            }
            (Some(c), Some(spread)) => {
                c.send_parts(r, spread);
                Ok(())
            }
            _ => {
                let tables = Tables {
                    traces: (&mut r.traces.iter().map(Cow::Borrowed), r.traces.len()),
                    agents: &mut std::iter::once(AgentPart::whole(r)),
                    caveats: None,
                };
                write_run(dir, scenario, self.file, run, r, format, tables)
            }
        }
    }
}

/// Creates an output directory. A path that cannot be a directory (a file is in the way,
/// an empty or invalid name) is bad input (exit status 2); a file system that refuses
/// (read-only, full, no permission) is a failure to write the results (exit status 1).
pub(crate) fn create_out_dir(dir: &Path) -> Result<(), Failure> {
    use std::io::ErrorKind::*;
    std::fs::create_dir_all(dir).map_err(|e| {
        let msg = format!("cannot create output directory {}: {e}", dir.display());
        match e.kind() {
            ReadOnlyFilesystem | StorageFull | QuotaExceeded | PermissionDenied => Failure::Run(msg),
            _ => Failure::Input(msg),
        }
    })
}

/// Solves the reference optimum of `file` for a run or a sweep and reports it through `say`:
/// the one place a solver failure gets its `--no-optimum` hint and the answer's certificate is
/// shown. A rank of a sharded job solves it with the other ranks and keeps its own part of
/// `x*` (`optimum::solve_shard`).
fn solve_reported(
    file: &ScenarioFile,
    method: OptimumMethod,
    say: &dyn Fn(&str),
    warn: bool,
    shard: Option<&aimd_core::Shard>,
) -> Result<aimd_core::Optimum, Failure> {
    let solved = match shard {
        None => solve(&file.scenario, method),
        Some(s) => aimd_core::optimum::solve_shard(&file.scenario, method, s),
    };
    let o = solved.map_err(|e| {
        let hint = " (use --no-optimum to run without the distance metrics)";
        match Failure::from_core(e) {
            Failure::Run(m) => Failure::Run(format!("{m}{hint}")),
            other => other,
        }
    })?;
    if let Some(w) = o.warning.as_ref().filter(|_| warn) {
        eprintln!("warning: optimum: {w}");
    }
    say(&format!(
        "optimum: {} ({}, largest KKT residual {:.1e}) in {:.3} s, {} iterations, objective {}, prices {}",
        o.method.name(),
        o.status.name(),
        o.kkt.max_violation(),
        o.seconds,
        o.iterations,
        o.objective,
        prices_text(file, &o.prices)
    ));
    Ok(o)
}

fn prices_text(file: &ScenarioFile, prices: &[f64]) -> String {
    file.scenario
        .resources()
        .iter()
        .zip(prices)
        .map(|(r, p)| format!("{} {p}", r.name))
        .collect::<Vec<_>>()
        .join(", ")
}

fn optimum(path: &Path, method: OptimumMethod, out: Option<&Path>, json: bool) -> Result<(), Failure> {
    let file = load(path)?;
    let o = solve(&file.scenario, method).map_err(Failure::from_core)?;
    if let Some(out) = out {
        // The error names the file.
        staged::write_atomic(out, |w| output::write_optimum(w, &file.scenario, &o))
            .map_err(|e| Failure::Run(format!("cannot write {e}")))?;
    }
    if json {
        return optimum_json(path, &file, &o, out);
    }
    println!(
        "optimum of {} ({} agents): method {}, {} iterations, {:.3} s",
        shown(path),
        file.scenario.n_agents(),
        o.method.name(),
        o.iterations,
        o.seconds
    );
    println!("objective {}", o.objective);
    println!(
        "status {} (success {}): KKT residuals {}",
        o.status.name(),
        o.success(),
        o.kkt.summary()
    );
    if let Some(w) = &o.warning {
        println!("warning: {w}");
    }
    println!("{:<14} {:>14} {:>24} {:>24}", "resource", "capacity", "price", "sum x*");
    let n = file.scenario.n_agents();
    for (j, r) in file.scenario.resources().iter().enumerate() {
        let sum: f64 = o.x[j * n..(j + 1) * n].iter().sum();
        println!("{:<14} {:>14} {:>24} {:>24}", r.name, r.capacity, o.prices[j], sum);
    }
    print_predicted_events(&file, &o);
    if let Some(out) = out {
        println!("x* written to {}", out.display());
    }
    Ok(())
}

/// `optimum --json`: the core's optimum as serde writes it (so every field it gains shows
/// up here), less `x` (n*m numbers: use `--out`), with the scenario's resources beside it.
fn optimum_json(path: &Path, file: &ScenarioFile, o: &aimd_core::Optimum, out: Option<&Path>) -> Result<(), Failure> {
    let mut optimum = serde_json::to_value(o).map_err(|e| Failure::Run(format!("cannot encode the optimum: {e}")))?;
    if let Some(map) = optimum.as_object_mut() {
        map.remove("x");
        map.insert("success".into(), serde_json::Value::Bool(o.success()));
    }
    let n = file.scenario.n_agents();
    let resources: Vec<serde_json::Value> = file
        .scenario
        .resources()
        .iter()
        .enumerate()
        .map(|(j, r)| {
            let sum: f64 = o.x[j * n..(j + 1) * n].iter().sum();
            serde_json::json!({
                "name": r.name,
                "capacity": r.capacity,
                "price": o.prices[j].is_finite().then_some(o.prices[j]),
                "sum_x": sum.is_finite().then_some(sum),
            })
        })
        .collect();
    // The event-rate law for every run, as the text output and summary.json give it.
    let predicted: Vec<serde_json::Value> = file
        .runs
        .iter()
        .map(|run| {
            let steps = run.config.steps;
            match output::PredictionSummary::new(&file.scenario, &run.config, steps, Some(o)) {
                Some(p) => serde_json::json!({"run": run.name, "steps": steps, "prediction": p}),
                None => {
                    let why = aimd_core::predict_events(&file.scenario, &run.config, Some(o))
                        .err()
                        .map_or_else(|| "no prediction".to_string(), |e| e.to_string());
                    serde_json::json!({"run": run.name, "steps": steps, "error": why})
                }
            }
        })
        .collect();
    let doc = serde_json::json!({
        "scenario": shown(path),
        "agents": n,
        "resources": resources,
        "optimum": optimum,
        "predicted_events": predicted,
        "x_file": out.map(|p| p.display().to_string()),
    });
    let text =
        serde_json::to_string_pretty(&doc).map_err(|e| Failure::Run(format!("cannot encode the optimum: {e}")))?;
    println!("{text}");
    Ok(())
}

/// How a scenario path is shown: `<stdin>` for `-`.
fn shown(path: &Path) -> String {
    if path.as_os_str() == "-" {
        "<stdin>".to_string()
    } else {
        path.display().to_string()
    }
}

/// The event-rate law for every run of the file (`docs/events.md`): per resource the
/// predicted fraction of steps with an event and the events of the run's steps.
fn print_predicted_events(file: &ScenarioFile, o: &aimd_core::Optimum) {
    println!("predicted events (docs/events.md):");
    for run in &file.runs {
        match aimd_core::predict_events(&file.scenario, &run.config, Some(o)) {
            Ok(p) => {
                let per: Vec<String> = file
                    .scenario
                    .resources()
                    .iter()
                    .zip(p.rate.iter().zip(&p.events))
                    .map(|(r, (rate, events))| format!("{} {events:.0} (rate {rate:.4})", r.name))
                    .collect();
                println!(
                    "  run {:?} ({}, {} steps, {} law): {}; {:.4} bits per step",
                    run.name,
                    run.config.algorithm,
                    run.config.steps,
                    p.law.name(),
                    per.join(", "),
                    p.bits_per_step
                );
                for c in &p.caveats {
                    println!("    caveat: {c}");
                }
            }
            Err(e) => println!("  run {:?}: no prediction: {e}", run.name),
        }
    }
}

fn validate(path: &Path) -> Result<(), Failure> {
    let file = load(path)?;
    let args = RunArgs {
        scenario: path.to_path_buf(),
        out: None,
        steps: None,
        seed: None,
        threads: None,
        no_optimum: false,
        format: Format::Csv,
        json: false,
        quiet: true,
        argv: 0,
    };
    prepare(&file, &args, None)?;
    let s = &file.scenario;
    println!(
        "{}: ok: {} agents ({} costs), {} resources ({})",
        shown(path),
        s.n_agents(),
        s.agents().cost().kind(),
        s.n_resources(),
        s.resources()
            .iter()
            .map(|r| r.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(spec) = &file.sweep {
        let sweep = spec
            .build(file.scenario.clone(), file.runs[0].config.clone())
            .map_err(Failure::from_core)?;
        println!(
            "  sweep: {} runs over {} of [defaults]",
            sweep.len(),
            sweep
                .columns()
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    for run in &file.runs {
        let c = &run.config;
        println!(
            "  run {:?}: {}, {} steps, seed {}, delay {}, record every {}, trace {:?}, optimum {}",
            run.name,
            c.algorithm,
            c.steps,
            c.seed,
            c.delay,
            c.record_every,
            c.trace,
            c.optimum
                .map_or("off".to_string(), |m| format!("{m:?}").to_ascii_lowercase())
        );
    }
    Ok(())
}

fn init(file: &Path, force: bool) -> Result<(), Failure> {
    if file.as_os_str() == "-" {
        print!("{}", example_scenario());
        return Ok(());
    }
    if file.exists() && !force {
        return Err(Failure::Input(format!(
            "{} already exists (pass --force to overwrite)",
            file.display()
        )));
    }
    // The error names the file.
    staged::write_atomic(file, |w| w.write_all(example_scenario().as_bytes()))
        .map_err(|e| Failure::Input(format!("cannot write {e}")))?;
    eprintln!(
        "wrote {}: edit it, check it with `aimd-cli validate {0}`, run it with `aimd-cli run {0}`",
        file.display()
    );
    Ok(())
}
