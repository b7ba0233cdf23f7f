//! The commented example scenario `aimd-cli init` writes.

/// A commented example scenario (the paper's experiment, shorter), for `aimd-cli init`.
pub fn example_scenario() -> &'static str {
    EXAMPLE
}

const EXAMPLE: &str = r#"# aimd scenario: resources, agents and the runs to carry out over them.
# Run it with `aimd-cli run FILE`; check it with `aimd-cli validate FILE`.
# Every key is documented in docs/cli.md. Unknown keys are errors.

# One [[resources]] table per shared resource, in order (the agents' resource 0, 1, ...).
[[resources]]
name = "RAM"                        # used in the output files; unique, non-empty
capacity = 32                       # C_j > 0
alpha = 0.025                       # additive increase alpha_j > 0
beta = 0.7                          # multiplicative decrease beta_j in [0, 1)
gamma_norm = 0.011111111111111112   # Gamma_j > 0 (here 1/90); the key "Gamma" is accepted too
threshold = 1.0                     # optional: events when demand > threshold * capacity, (0, 1]

[[resources]]
name = "CPU"
capacity = 20
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112

# The agents: either the paper's tourist costs (3 resources: RAM, CPU, disk) ...
[agents]
tourist = { count = 60, seed = 1 }
# ... or separable polynomial costs from a CSV with header agent,resource,coef,power
# (one row per term c * x^p; path relative to this file):
# csv = "agents.csv"

# Values every run inherits unless it sets its own (all optional).
[defaults]
steps = 5000          # K >= 1
record_every = 10     # metrics every this many steps (default: max(1, steps / 1000))
delay = 1             # feedback delay in steps; 1 is the paper's timing
trace = [42]          # agents whose every step is written to traces.csv
optimum = true        # true (= "auto"), false, "auto", "clarabel", "separable" or "dual"
# control = { policy = "integral", gain = 0.01 }  # thresholds that hold capacity (default: fixed)
# population = { leave = [{ step = 2500, agents = [0, 4, 8] }], join = [{ step = 4000, agents = [59] }] }
#                       # agents that come and go (an agent whose first change is a join starts absent),
#                       # or { random = { initial, arrival_rate, mean_lifetime, cap, seed } }
# channel = { loss = { model = "independent", p = 0.1 }, extra_delay = { model = "uniform", max = 3 } }
#                       # a lossy, late channel (loss models: independent, gilbert_elliott)
# averaging = { kind = "exponential", weight = 0.001 }  # or { kind = "window", steps = 500 }; default full
# capacity = { change = [{ step = 2500, scale = 0.7 }] }  # capacities that move: change, ramp, periodic, trace

# One [[runs]] table per run; each writes its own output directory named after it.
[[runs]]
name = "d-aimd"
algorithm = "deterministic"   # "deterministic" (D-AIMD), "stochastic" (S-AIMD) or "classic"

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
seed = 7                      # seed of S-AIMD's random draws (default 0)
"#;
