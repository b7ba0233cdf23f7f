use super::runs::DEFAULT_STEPS;
use super::*;
use crate::model::averaging::Averaging;
use crate::model::config::{Algorithm, OptimumMethod};
use crate::model::sweep::SweepValue;

const RES: &str = r#"
[[resources]]
name = "RAM"
capacity = 32
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 20.0
alpha = 0.02
beta = 0.85
Gamma = 0.011111111111111112
threshold = 0.9

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112
"#;

fn parse(text: &str) -> Result<ScenarioFile> {
    ScenarioFile::from_toml_str(text, Path::new("."), "test.toml")
}

fn with_agents(extra: &str) -> String {
    format!("{RES}\n[agents]\ntourist = {{ count = 60, seed = 1 }}\n{extra}")
}

fn err(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

/// `line L, column` for the 1-based line of the last occurrence of `needle` in `text`.
fn at(text: &str, needle: &str) -> String {
    let line = text[..text.rfind(needle).unwrap()].matches('\n').count() + 1;
    format!("line {line}, column")
}

#[test]
fn example_parses_to_the_paper_setup() {
    let f = parse(example_scenario()).unwrap();
    assert_eq!(f.scenario.resources(), Resource::paper().as_slice());
    assert_eq!(f.scenario.n_agents(), 60);
    let names: Vec<_> = f.runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["d-aimd", "s-aimd"]);
    assert_eq!(f.runs[0].config.algorithm, Algorithm::Deterministic);
    assert_eq!(f.runs[1].config.algorithm, Algorithm::Stochastic);
    assert_eq!((f.runs[1].config.seed, f.runs[0].config.seed), (7, 0));
    for r in &f.runs {
        assert_eq!(r.config.steps, 5000);
        assert_eq!(r.config.record_every, 10);
        assert_eq!(r.config.trace, vec![42]);
        assert_eq!(r.config.optimum, Some(OptimumMethod::Auto));
    }
    assert_eq!(f.agents, AgentSource::Tourist { count: 60, seed: 1 });
}

#[test]
fn resources_accept_integers_the_gamma_alias_and_a_threshold() {
    let f = parse(&with_agents("")).unwrap();
    let r = f.scenario.resources();
    assert_eq!(r[0].capacity, 32.0);
    assert_eq!(r[1].gamma_norm, 1.0 / 90.0);
    assert_eq!((r[0].threshold, r[1].threshold), (1.0, 0.9));
}

#[test]
fn no_runs_gives_one_run_from_the_defaults() {
    let f = parse(&with_agents(
        "[defaults]\nsteps = 2500\nalgorithm = \"s-aimd\"\noptimum = false\n",
    ))
    .unwrap();
    assert_eq!(f.runs.len(), 1);
    let r = &f.runs[0];
    assert_eq!(r.name, "stochastic");
    assert_eq!(r.config.steps, 2500);
    assert_eq!(r.config.record_every, 2);
    assert_eq!(r.config.delay, 1);
    assert_eq!(r.config.optimum, None);
    let f = parse(&with_agents("")).unwrap();
    assert_eq!(
        f.runs[0].config,
        RunConfig::new(Algorithm::Deterministic, DEFAULT_STEPS)
    );
}

#[test]
fn runs_override_defaults() {
    let f = parse(&with_agents(
        "[defaults]\nsteps = 100\ndelay = 2\noptimum = \"separable\"\n\
             [[runs]]\nname = \"a\"\n[[runs]]\nname = \"b\"\nsteps = 50\ndelay = 0\noptimum = \"clarabel\"\n",
    ))
    .unwrap();
    let (a, b) = (&f.runs[0].config, &f.runs[1].config);
    assert_eq!((a.steps, a.delay, a.optimum), (100, 2, Some(OptimumMethod::Separable)));
    assert_eq!((b.steps, b.delay, b.optimum), (50, 0, Some(OptimumMethod::Clarabel)));
}

#[test]
fn syntax_errors_keep_line_and_column() {
    let text = format!("{RES}\n[agents\n");
    let e = err(&text);
    assert!(e.starts_with("test.toml: TOML parse error at "), "{e}");
    assert!(e.contains(&at(&text, "[agents")), "{e}");
}

#[test]
fn bad_values_name_the_key_path_value_and_range() {
    let text = with_agents("").replace("beta = 0.85", "beta = 1.5");
    let e = err(&text);
    assert_eq!(
        e,
        "resources[1].beta = 1.5 is out of range: expected a number in [0, 1)"
    );
    let e = err(&with_agents("").replace("capacity = 25", "capacity = -3"));
    assert!(
        e.starts_with("resources[2].capacity = -3 is out of range: expected"),
        "{e}"
    );
    let e = err(&with_agents("").replace("threshold = 0.9", "threshold = 0"));
    assert!(e.starts_with("resources[1].threshold = 0 is out of range"), "{e}");
    let e = err(&with_agents("[[runs]]\nname = \"x\"\nsteps = 0\n"));
    assert!(e.starts_with("runs[0].steps = 0 is out of range"), "{e}");
    let e = err(&with_agents("[defaults]\nrecord_every = 0\n[[runs]]\nname = \"x\"\n"));
    assert!(e.starts_with("defaults.record_every = 0 is out of range"), "{e}");
    let e = err(&with_agents(
        "[defaults]\ntrace = [3]\n[[runs]]\n[[runs]]\nalgorithm = \"stochastic\"\ntrace = [1, 60]\n",
    ));
    assert!(
        e.starts_with("runs[1].trace[1] = 60 is out of range: expected an agent index in 0..60"),
        "{e}"
    );
    let e = err(&with_agents("[[runs]]\nalgorithm = \"fast\"\n"));
    assert!(e.starts_with("runs[0].algorithm = \"fast\""), "{e}");
    let e = err(&with_agents("[[runs]]\nname = \"../up\"\n"));
    assert!(e.starts_with("runs[0].name = \"../up\""), "{e}");
    let e = err(&format!("{RES}\n[agents]\ntourist = {{ count = 0 }}\n"));
    assert!(e.starts_with("agents.tourist.count = 0 is out of range"), "{e}");
}

#[test]
fn type_errors_and_unknown_keys_point_at_the_line() {
    let text = with_agents("[[runs]]\nsteps = \"many\"\n");
    let e = err(&text);
    assert!(e.contains(&at(&text, "steps")) && e.contains("expected u64"), "{e}");
    let text = with_agents("[[runs]]\nstesp = 10\n");
    let e = err(&text);
    assert!(
        e.contains("unknown field `stesp`") && e.contains(&at(&text, "stesp")),
        "{e}"
    );
    let text = with_agents("").replace("alpha = 0.02\n", "alpha = 0.02\nbeat = 1\n");
    let e = err(&text);
    assert!(
        e.contains("unknown field `beat`") && e.contains(&at(&text, "beat")),
        "{e}"
    );
    let e = err(&with_agents("[[runs]]\noptimum = \"maybe\"\n"));
    assert!(e.contains("\"clarabel\""), "{e}");
    let text = with_agents("[defaults]\nsteps = -5\n");
    let e = err(&text);
    assert!(e.contains(&at(&text, "steps")), "{e}");
    let e = err("[agents]\ntourist = { count = 5 }\n");
    assert!(e.contains("missing field `resources`"), "{e}");
}

#[test]
fn duplicate_and_defaulted_run_names() {
    let f = parse(&with_agents("[[runs]]\n[[runs]]\nalgorithm = \"stochastic\"\n")).unwrap();
    assert_eq!(f.runs[0].name, "deterministic");
    assert_eq!(f.runs[1].name, "stochastic");
    let e = err(&with_agents("[[runs]]\nname = \"A\"\n[[runs]]\nname = \"a\"\n"));
    assert!(e.starts_with("runs[1].name = \"a\""), "{e}");
    let e = err(&with_agents("[defaults]\nname = \"a\"\n[[runs]]\n"));
    assert!(e.starts_with("defaults.name"), "{e}");
}

#[test]
fn agents_need_exactly_one_source_and_csv_paths_are_relative() {
    let e = err(&format!("{RES}\n[agents]\n"));
    assert!(e.contains("exactly one"), "{e}");
    let dir = std::env::temp_dir().join(format!("aimd-scenario-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = format!("{RES}\n[agents]\ncsv = \"costs.csv\"\n");
    let e = ScenarioFile::from_toml_str(&text, &dir, "x.toml").unwrap_err();
    assert!(e.is_input_error());
    assert!(
        e.to_string().contains(&dir.join("costs.csv").display().to_string()),
        "{e}"
    );
    let mut csv = String::from("agent,resource,coef,power\n");
    for i in 0..4 {
        for j in 0..3 {
            csv.push_str(&format!("{i},{j},{},2\n", i + j + 1));
        }
    }
    std::fs::write(dir.join("costs.csv"), csv).unwrap();
    std::fs::write(dir.join("s.toml"), &text).unwrap();
    let f = ScenarioFile::from_path(&dir.join("s.toml")).unwrap();
    assert_eq!(f.scenario.n_agents(), 4);
    assert_eq!(f.agents, AgentSource::Csv(dir.join("costs.csv")));
    // Two resources for costs over three is an input error naming the first row beyond them.
    let two = format!(
        "{}\n[agents]\ncsv = \"costs.csv\"\n",
        &RES[..RES.rfind("[[resources]]").unwrap()]
    );
    let e = ScenarioFile::from_toml_str(&two, &dir, "x.toml").unwrap_err();
    assert!(
        e.to_string()
            .contains("costs.csv:4: resource = 2 is out of range: expected an index of the scenario's 2 [[resources]]"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn control_policy_per_run_or_from_defaults_with_key_paths() {
    use crate::model::control::ControlPolicy;
    let file = parse(&with_agents(
            "[defaults]\ncontrol = { policy = \"integral\", gain = 0.01 }\n\
             [[runs]]\nname = \"a\"\n\
             [[runs]]\nname = \"b\"\ncontrol = { policy = \"integral\", gain = 0.1, min_threshold = 0.9, max_threshold = 1.2 }\n\
             [[runs]]\nname = \"c\"\ncontrol = { policy = \"fixed\" }\n",
        ))
        .unwrap();
    let c: Vec<&ControlPolicy> = file.runs.iter().map(|r| &r.config.control).collect();
    assert_eq!(c[0], &ControlPolicy::integral(0.01));
    assert_eq!(
        c[1],
        &ControlPolicy::Integral {
            gain: 0.1,
            min_threshold: 0.9,
            max_threshold: 1.2
        }
    );
    assert_eq!(c[2], &ControlPolicy::Fixed);
    let plain = parse(&with_agents("")).unwrap();
    assert_eq!(plain.runs[0].config.control, ControlPolicy::Fixed);

    let e = err(&with_agents(
        "[defaults]\ncontrol = { policy = \"integral\", gain = -1 }\n",
    ));
    assert_eq!(
        e,
        "defaults.control.gain = -1 is out of range: expected a finite number in (0, 1]"
    );
    let e = err(&with_agents(
        "[[runs]]\ncontrol = { policy = \"integral\", gain = 0.01, min_threshold = 0.9, max_threshold = 0.8 }\n",
    ));
    assert!(
        e.starts_with("runs[0].control.max_threshold = 0.8 is out of range"),
        "{e}"
    );
    let e = err(&with_agents(
        "[defaults]\ncontrol = { policy = \"integral\", gain = 0.01 }\n\
             [[runs]]\ncontrol = { policy = \"integral\", gain = 0.01, min_threshold = 0 }\n",
    ));
    assert!(
        e.starts_with("runs[0].control.min_threshold = 0 is out of range"),
        "{e}"
    );
    for bad in [
        "control = { policy = \"integral\", gain = 0.01, gian = 2 }",
        "control = { policy = \"pid\" }",
        "control = { policy = \"integral\" }",
        "control = { gain = 0.01 }",
    ] {
        let text = with_agents(&format!("[[runs]]\n{bad}\n"));
        let e = err(&text);
        assert!(e.contains(&at(&text, "control")), "{bad}: {e}");
    }
}

#[test]
fn variants_without_parameters_reject_stray_keys() {
    for (bad, key, stray, said) in [
        (
            "control = { policy = \"fixed\", gain = 0.01 }",
            "control",
            "gain",
            "policy `fixed` takes no parameters; `gain` is a parameter of policy `integral`",
        ),
        (
            "control = { policy = \"fixed\", gian = 0.01 }",
            "control",
            "gian",
            "policy `fixed` takes no parameters; no policy takes `gian` (policy `integral` takes `gain`, ",
        ),
        (
            "channel = { loss = { model = \"none\", p = 0.5 } }",
            "loss",
            "p",
            "loss model `none` takes no parameters; `p` is a parameter of loss model `independent`",
        ),
        (
            "channel = { extra_delay = { model = \"none\", steps = [1, 2] } }",
            "extra_delay",
            "steps",
            "extra_delay model `none` takes no parameters; `steps` is a parameter of extra_delay model \
                 `per_agent`",
        ),
        (
            "averaging = { kind = \"full\", weight = 0.5 }",
            "averaging",
            "weight",
            "averaging kind `full` takes no parameters; `weight` is a parameter of averaging kind `exponential`",
        ),
    ] {
        let text = with_agents(&format!("[[runs]]\n{bad}\n"));
        let e = err(&text);
        assert!(
            e.contains(&format!("unknown field `{stray}`: {said}")) && e.contains(&at(&text, key)),
            "{bad}: {e}"
        );
        // Without the stray key the same variant is accepted.
        let fine = bad.replace(&format!(", {stray} = 0.01"), "");
        let fine = fine
            .replace(&format!(", {stray} = 0.5"), "")
            .replace(", steps = [1, 2]", "");
        parse(&with_agents(&format!("[[runs]]\n{fine}\n"))).unwrap();
    }
}

#[test]
fn population_channel_and_averaging_per_run() {
    use crate::{ChangeKind, Channel, ExtraDelay, Loss};
    let file = parse(&with_agents(
            "[defaults]\nsteps = 1000\nchannel = { loss = { model = \"independent\", p = 0.1 } }\n\
             [[runs]]\nname = \"churn\"\npopulation = { leave = [{ step = 500, agents = [1, 2] }], join = [{ step = 700, agents = [3] }] }\n\
             averaging = { kind = \"window\", steps = 200 }\n\
             [[runs]]\nname = \"random\"\npopulation = { random = { initial = 40, arrival_rate = 0.05, mean_lifetime = 300.0, cap = 60, seed = 2 } }\n\
             channel = { loss = { model = \"gilbert_elliott\", good_to_bad = 0.1, bad_to_good = 0.3, loss_good = 0.0, loss_bad = 0.5 }, extra_delay = { model = \"uniform\", max = 3 } }\n\
             averaging = { kind = \"exponential\", weight = 0.01 }\n",
        ))
        .unwrap();
    let churn = &file.runs[0].config;
    assert_eq!(churn.population.absent_at_start, vec![3]);
    assert_eq!(churn.population.changes.len(), 3);
    assert!(
        churn
            .population
            .changes
            .iter()
            .any(|c| c.agent == 3 && c.kind == ChangeKind::Join && c.step == 700)
    );
    assert_eq!(churn.channel.loss, Loss::Independent { p: 0.1 });
    assert_eq!(churn.averaging, Averaging::Window { steps: 200 });
    let random = &file.runs[1].config;
    assert!(random.population.changes.is_empty(), "drawn when the run starts");
    let drawn = random.population.drawn(60, random.steps).unwrap();
    assert_eq!(drawn.absent_at_start, (40..60).collect::<Vec<_>>());
    assert!(!drawn.changes.is_empty());
    assert_eq!(random.channel.extra_delay, ExtraDelay::Uniform { max: 3 });
    assert_eq!(random.averaging, Averaging::Exponential { weight: 0.01 });
    let plain = parse(&with_agents("")).unwrap();
    assert_eq!(plain.runs[0].config.channel, Channel::default());
    assert_eq!(plain.runs[0].config.averaging, Averaging::Full);
}

#[test]
fn population_channel_and_averaging_errors_name_the_key() {
    let e = err(&with_agents(
        "[[runs]]\npopulation = { leave = [{ step = 5, agents = [60] }] }\n",
    ));
    assert_eq!(
        e,
        "runs[0].population.leave[0].agents[0] = 60 is out of range: expected an agent index in 0..60"
    );
    // Named by the key as written, in [defaults] too; input errors get the run's path.
    let e = err(&with_agents(
        "[defaults]\npopulation = { join = [{ step = 1, agents = [0] }, { step = 5, agents = [3, 61] }] }\n[[runs]]\n",
    ));
    assert_eq!(
        e,
        "defaults.population.join[1].agents[1] = 61 is out of range: expected an agent index in 0..60"
    );
    let e = err(&with_agents(
        "[[runs]]\n[[runs]]\nname = \"b\"\nchannel = { extra_delay = { model = \"per_agent\", steps = [1] } }\n",
    ));
    assert!(
        e.starts_with("runs[1].channel.extra_delay.steps: 1 values given"),
        "{e}"
    );
    let e = err(&with_agents(
        "[defaults]\nchannel = { loss = { model = \"independent\", p = 2 } }\n",
    ));
    assert_eq!(
        e,
        "defaults.channel.loss.p = 2 is out of range: expected a probability in [0, 1]"
    );
    let e = err(&with_agents("[[runs]]\naveraging = { kind = \"window\", steps = 0 }\n"));
    assert!(e.starts_with("runs[0].averaging.steps = 0 is out of range"), "{e}");
    let e = err(&with_agents(
        "[[runs]]\npopulation = { random = { initial = 10, arrival_rate = 0.1, mean_lifetime = 5.0, cap = 70 } }\n",
    ));
    assert!(
        e.starts_with("runs[0].population.random.cap = 70 is out of range"),
        "{e}"
    );
    for bad in [
        "population = { leave = [{ step = 5, agent = [1] }] }",
        "channel = { loss = { model = \"burst\" } }",
        "channel = { lose = { model = \"independent\", p = 0.1 } }",
        "averaging = { kind = \"window\", step = 5 }",
    ] {
        let text = with_agents(&format!("[[runs]]\n{bad}\n"));
        let e = err(&text);
        let key = bad.split(' ').next().unwrap();
        assert!(e.contains(&at(&text, key)), "{bad}: {e}");
    }
}

#[test]
fn a_sweep_table_keeps_the_grid_in_file_order() {
    let f = parse(&with_agents(
            "[defaults]\nsteps = 100\nalgorithm = \"stochastic\"\n\
             [sweep]\nseeds = 3\ngrid = { threshold = [1.0, 0.98], delay = [1, 2], algorithm = [\"d-aimd\", \"s-aimd\"] }\n",
        ))
        .unwrap();
    let spec = f.sweep.as_ref().unwrap();
    assert_eq!(spec.columns, ["threshold", "delay", "algorithm"]);
    assert_eq!(spec.seeds, Some(vec![0, 1, 2]));
    assert_eq!(f.runs.len(), 1);
    assert_eq!(f.runs[0].name, "sweep");
    let sweep = spec.build(f.scenario.clone(), f.runs[0].config.clone()).unwrap();
    assert_eq!(sweep.len(), 2 * 2 * 2 * 3);
    assert_eq!(sweep.config(0).algorithm, Algorithm::Deterministic);
    assert_eq!(sweep.config(3).algorithm, Algorithm::Stochastic);
    assert_eq!((sweep.config(6).delay, sweep.config(6).steps), (2, 100));

    let f = parse(&with_agents(
        "[sweep]\nseeds = [4, 9]\npoints = [{ loss_rate = 0.1, delay = 2 }, { delay = 3, loss_rate = 0 }]\n",
    ))
    .unwrap();
    let spec = f.sweep.unwrap();
    assert!(spec.is_points);
    assert_eq!(spec.columns, ["loss_rate", "delay"]);
    assert_eq!(spec.values[1], [SweepValue::Int(0), SweepValue::Int(3)]);
}

#[test]
fn sweep_tables_are_checked_like_runs() {
    let e = err(&with_agents("[[runs]]\n[sweep]\nseeds = 2\n"));
    assert!(e.starts_with("sweep: a file with [sweep] has no [[runs]]"), "{e}");
    let e = err(&with_agents("[sweep]\n"));
    assert!(e.contains("nothing to sweep"), "{e}");
    let e = err(&with_agents("[sweep]\ngrid = { threshold = [1.0, 2.0] }\n"));
    assert!(
        e.starts_with("sweep run 1 (threshold = 2): resources[0].threshold = 2 is out of range"),
        "{e}"
    );
    let e = err(&with_agents("[sweep]\npoints = [{ delay = 1 }, { seed = 2 }]\n"));
    assert!(e.starts_with("sweep.points[1]: sets no delay"), "{e}");
    let text = with_agents("[sweep]\ngird = { delay = [1] }\n");
    let e = err(&text);
    assert!(
        e.contains("unknown field `gird`") && e.contains(&at(&text, "gird")),
        "{e}"
    );
    let e = err(&with_agents("[sweep]\nseeds = []\n"));
    assert!(e.starts_with("sweep.seeds = 0 seeds is out of range"), "{e}");
    // Sizes named by what was written, checked before anything of that size is made.
    let e = err(&with_agents("[sweep]\nseeds = 1000000000000\n"));
    assert!(
        e.starts_with("sweep.seeds = 1000000000000 is out of range: expected a count of at most 10000000"),
        "{e}"
    );
    let e = err(&with_agents(
        "[sweep]\nseeds = 5000000\ngrid = { delay = [1, 2], threshold = [1.0, 0.9] }\n",
    ));
    assert!(
        e.starts_with(
            "sweep = 20000000 runs (2 delay x 2 threshold x 5000000 seed) is out of range: expected at most \
                 10000000 runs"
        ),
        "{e}"
    );
}
