//! The long help of `aimd-cli --help` and `aimd-cli run --help`: the scenario format, the
//! output layout, memory, progress, signals and exit statuses.

/// Shown after the options of `--help` (not of `-h`).
pub(crate) const FORMAT_HELP: &str = "\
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
                   derivative_spread[], sum_average[], total_demand[], cost_average};
                   with moving capacities also capacity {last[], band, mean_distance,
                   changes [{start, end, settle_steps, overshoot[], overshoot_steps[]}]}
  timeseries.csv   one row per recorded step and resource: step,resource,total_demand,events,
                   sum_average,grad_min,grad_max,grad_mean,grad_std,grad_spread,
                   mean_rel_distance,max_abs_distance,cost_ratio,lambda_clamped,cost_average,
                   cost_demand,threshold (distance columns empty without an optimum; costs repeat
                   per resource; threshold is gamma_j(k), moving under the integral controller),
                   then capacity,demand_ratio,average_ratio when the capacities move (the
                   scenario's capacity key; distances are then to x*(k) of C(k))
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
