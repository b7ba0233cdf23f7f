//! Bad input gives exit status 2 and a message naming the place (line and column, key path,
//! file); a failure during a run gives 1; never a panic.

mod cli_common;

use cli_common::*;

/// Runs `args`, expects exit status `code` and returns stderr (which must not show a panic).
fn fails(args: &[&str], code: i32) -> String {
    let a = cli().args(args).assert().code(code);
    let stderr = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(
        !stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"),
        "{stderr}"
    );
    assert!(stderr.starts_with("error"), "{stderr}");
    stderr
}

fn data(name: &str) -> String {
    repo(&format!("tests/data/{name}")).display().to_string()
}

#[test]
fn toml_syntax_error_shows_line_and_column() {
    for cmd in ["run", "validate", "optimum"] {
        let e = fails(&[cmd, &data("bad_syntax.toml")], 2);
        assert!(e.contains("bad_syntax.toml"), "{e}");
        assert!(e.contains("line 4, column 9"), "{e}");
    }
}

#[test]
fn bad_value_names_key_path_value_and_range() {
    let e = fails(&["validate", &data("bad_value.toml")], 2);
    assert!(
        e.contains("resources[1].beta = 1.5 is out of range: expected a number in [0, 1)"),
        "{e}"
    );
    assert!(e.contains("bad_value.toml"), "{e}");
}

#[test]
fn unknown_key_is_an_error_with_its_line() {
    let e = fails(&["run", &data("unknown_key.toml")], 2);
    assert!(
        e.contains("unknown field `bta`") && e.contains("line 12, column 1"),
        "{e}"
    );
}

#[test]
fn missing_agents_csv_names_the_path_tried() {
    let e = fails(&["run", &data("missing_csv.toml")], 2);
    let tried = repo("tests/data/no_such_agents.csv");
    assert!(e.contains(&tried.display().to_string()), "{e}");
}

#[test]
fn missing_scenario_file_and_bad_arguments() {
    let e = fails(&["run", "/nonexistent/scenario.toml"], 2);
    assert!(e.contains("/nonexistent/scenario.toml"), "{e}");
    let paper = repo("scenarios/paper.toml").display().to_string();
    // clap's usage errors are exit status 2 as well.
    fails(&["run", &paper, "--steps", "0"], 2);
    fails(&["run", &paper, "--threads", "0"], 2);
    fails(&["optimum", &paper, "--method", "magic"], 2);
    // The dual decomposition is for coupled quadratics; the paper's costs are separable.
    let e = fails(&["optimum", &paper, "--method", "dual"], 2);
    assert!(
        e.contains("optimum method = dual is out of range") && e.contains("separable costs"),
        "{e}"
    );
    fails(&["frobnicate"], 2);
}

#[test]
fn output_directory_that_cannot_be_created() {
    let work = tempfile::tempdir().unwrap();
    let blocker = work.path().join("file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let e = fails(
        &[
            "run",
            "-q",
            &data("small.toml"),
            "--steps",
            "5",
            "--out",
            &blocker.display().to_string(),
        ],
        2,
    );
    assert!(e.contains("cannot create output directory"), "{e}");
}

#[test]
fn run_keeping_too_much_in_memory_is_refused_before_running() {
    let paper = repo("scenarios/paper.toml").display().to_string();
    let e = fails(&["run", &paper, "--steps", "100000000000"], 2);
    assert!(
        e.contains("TiB") && e.contains("runs[d-aimd].record_every = 10 over 100000000000 steps"),
        "{e}"
    );
}

#[test]
fn failure_during_a_run_exits_1() {
    // Demands overflow to infinity after two steps: the core stops the run with an error.
    let work = tempfile::tempdir().unwrap();
    std::fs::write(
        work.path().join("a.csv"),
        "agent,resource,coef,power\n0,0,1,2\n1,0,2,2\n",
    )
    .unwrap();
    let scenario = "[[resources]]\nname = \"r\"\ncapacity = 1.7e308\nalpha = 1e308\nbeta = 0.5\ngamma_norm = 0.1\n\
                    [agents]\ncsv = \"a.csv\"\n[defaults]\nsteps = 10\noptimum = false\n";
    std::fs::write(work.path().join("s.toml"), scenario).unwrap();
    let out = work.path().join("o");
    let e = fails(
        &[
            "run",
            "-q",
            &work.path().join("s.toml").display().to_string(),
            "--out",
            &out.display().to_string(),
        ],
        1,
    );
    assert!(e.contains("non-finite"), "{e}");
    assert!(!out.join("deterministic/summary.json").exists());
}

/// A size or a field the program infers from what was written is named by what was written:
/// the agents CSV line that holds an impossible agent or resource index (not a memory error
/// about a number of agents the file never states), and the control policy given a key it
/// does not take (with the policies that take it, not "there are no fields").
#[test]
fn inferred_sizes_and_fields_name_what_was_written() {
    let work = tempfile::tempdir().unwrap();
    let scenario = |body: &str, csv: &str| {
        std::fs::write(work.path().join("a.csv"), format!("agent,resource,coef,power\n{csv}")).unwrap();
        let text = format!(
            "[[resources]]\nname = \"r\"\ncapacity = 2\nalpha = 0.1\nbeta = 0.5\ngamma_norm = 0.1\n\
             [agents]\ncsv = \"a.csv\"\n[defaults]\nsteps = 10\noptimum = false\n{body}"
        );
        let path = work.path().join("s.toml");
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    };
    for index in ["1000000000000", "18446744073709551615"] {
        let s = scenario("", &format!("0,0,1,2\n{index},0,1,2\n"));
        for cmd in ["validate", "run"] {
            let e = fails(&[cmd, &s], 2);
            assert!(
                e.contains(&format!(
                    "a.csv:3: agent = {index} is the largest agent index, so the file would hold"
                )) && e.contains("but its 2 row(s) can give at most 2 a term"),
                "{e}"
            );
        }
    }
    let s = scenario("", "0,0,1,2\n0,1,1,2\n");
    let e = fails(&["validate", &s], 2);
    assert!(
        e.contains("a.csv:3: resource = 1 is out of range: expected an index of the scenario's 1 [[resources]]"),
        "{e}"
    );
    let s = scenario("control = { policy = \"fixed\", gain = 0.01 }\n", "0,0,1,2\n");
    let e = fails(&["validate", &s], 2);
    assert!(
        e.contains(
            "unknown field `gain`: policy `fixed` takes no parameters; `gain` is a parameter of policy `integral`"
        ) && e.contains("line 12"),
        "{e}"
    );
}
