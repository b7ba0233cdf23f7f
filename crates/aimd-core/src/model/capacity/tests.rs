use super::*;
use crate::model::resource::Resource;
use std::path::Path;
use std::sync::Arc;

fn jump(step: u64, value: f64) -> Knot {
    Knot {
        step,
        value,
        ramp: false,
    }
}

fn ramp(step: u64, value: f64) -> Knot {
    Knot {
        step,
        value,
        ramp: true,
    }
}

fn resources() -> Vec<Resource> {
    Resource::paper()
}

fn raw(toml_text: &str) -> RawCapacity {
    toml::from_str(toml_text).unwrap()
}

fn schedule(toml_text: &str, steps: u64) -> Result<CapacitySchedule> {
    raw(toml_text).schedule(&resources(), steps, Path::new("."))
}

fn err(toml_text: &str, steps: u64) -> String {
    schedule(toml_text, steps).unwrap_err().to_string()
}

#[test]
fn jumps_hold_and_ramps_interpolate_between_their_knots() {
    let s = CapacitySchedule::from_knots(vec![vec![jump(10, 6.0), jump(20, 6.0), ramp(30, 8.0)]], None).unwrap();
    let at = |k| {
        let mut c = [0.0];
        s.fill(&[10.0], k, &mut c);
        c[0]
    };
    assert_eq!([at(0), at(9), at(10), at(20)], [10.0, 10.0, 6.0, 6.0]);
    assert_eq!(at(25), 7.0); // half way from 6 at step 20 to 8 at step 30
    assert_eq!([at(30), at(1_000)], [8.0, 8.0]);
    // A ramp is a change from its start; the knot that repeats 6 is none.
    assert_eq!(
        s.changes(&[10.0]),
        vec![Change { start: 10, end: 10 }, Change { start: 20, end: 30 }]
    );
}

#[test]
fn the_cursor_reads_what_a_search_reads_and_periods_repeat_bit_for_bit() {
    let p = Periodic {
        period: 7,
        amplitude: vec![0.3, 0.0],
        phase: 2,
    };
    let knots = vec![vec![jump(5, 4.0), ramp(17, 9.0), jump(40, 2.0)], vec![]];
    let s = Arc::new(CapacitySchedule::from_knots(knots, Some(p)).unwrap());
    let base = [10.0, 3.0];
    let mut cursor = Cursor::new(s.clone(), base.to_vec());
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    for k in 0..60 {
        cursor.fill(k, &mut a);
        s.fill(&base, k, &mut b);
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "step {k}");
        assert!(a.iter().all(|&c| c > 0.0));
    }
    // Reading back in time is still right.
    cursor.fill(6, &mut a);
    s.fill(&base, 6, &mut b);
    assert_eq!(a, b);
    // After the last knot only the profile moves: one period later, the same bits.
    s.fill(&base, 41, &mut a);
    s.fill(&base, 48, &mut b);
    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    assert_eq!(b[1], 3.0); // amplitude 0
}

#[test]
fn the_raw_keys_compile_into_knots_in_the_order_they_take_effect() {
    let s = schedule(
        r#"
        ramp = [{ from = 300, to = 400, value = [30, 18, 24] }]
        change = [{ step = 100, scale = 0.5 }, { step = 401, scale = [1, 1, 2] }]
        band = 0.1
        "#,
        1_000,
    )
    .unwrap();
    let mut c = [0.0; 3];
    s.fill(&[32.0, 20.0, 25.0], 350, &mut c);
    assert_eq!(c, [23.0, 14.0, 18.25]); // half way from (16, 10, 12.5) to (30, 18, 24)
    s.fill(&[32.0, 20.0, 25.0], 400, &mut c);
    assert_eq!(c, [30.0, 18.0, 24.0]);
    s.fill(&[32.0, 20.0, 25.0], 401, &mut c);
    assert_eq!(c, [32.0, 20.0, 50.0]); // a change may follow a ramp's end, not land on it
    assert_eq!(s.band(), 0.1);
    assert_eq!(s.changes(&[32.0, 20.0, 25.0]).len(), 3);
}

#[test]
fn a_schedule_that_never_leaves_the_capacities_is_the_constant_one() {
    let s = schedule(
        "change = [{ step = 10, scale = 1 }]\nperiodic = { period = 50, amplitude = 0 }",
        100,
    )
    .unwrap();
    assert!(s.is_constant());
    assert_eq!(s, CapacitySchedule::default());
    assert!(
        !schedule("change = [{ step = 10, scale = 0.9 }]", 100)
            .unwrap()
            .is_constant()
    );
}

#[test]
fn bad_keys_are_named_with_their_values() {
    let cases = [
        (
            "change = [{ step = 10 }]",
            "capacity.change[0]: give exactly one of `value`",
        ),
        (
            "change = [{ step = 10, value = 1, scale = 1 }]",
            "capacity.change[0]: give exactly one",
        ),
        (
            "change = [{ step = 10, scale = -1 }]",
            "capacity.change[0].scale[0] = -1 is out of range",
        ),
        (
            "change = [{ step = 10, value = [1, 2] }]",
            "capacity.change[0].value: 2 values given",
        ),
        (
            "change = [{ step = 10, value = [1, nan, 2] }]",
            "capacity.change[0].value[1] = NaN",
        ),
        (
            "change = [{ step = 500, scale = 0.5 }]",
            "capacity.change[0].step = 500 is out of range",
        ),
        (
            "ramp = [{ from = 50, to = 50, scale = 0.5 }]",
            "capacity.ramp[0].to = 50 is out of range",
        ),
        (
            "ramp = [{ from = 10, to = 50, scale = 0.5 }]\nchange = [{ step = 30, scale = 2 }]",
            "capacity.change[0].step: 30 falls on capacity.ramp[0] (steps 10..=50)",
        ),
        (
            "change = [{ step = 30, scale = 2 }, { step = 30, scale = 3 }]",
            "capacity.change[1].step: 30 falls on capacity.change[0]",
        ),
        (
            "periodic = { period = 1, amplitude = 0.1 }",
            "capacity.periodic.period = 1 is out of range",
        ),
        (
            "periodic = { period = 10, amplitude = 1.0 }",
            "capacity.periodic.amplitude[0] = 1 is out of range",
        ),
        (
            "periodic = { period = 10, amplitude = 0.2, phase = 10 }",
            "capacity.periodic.phase = 10",
        ),
        ("band = 0", "capacity.band = 0 is out of range"),
        (
            "trace = \"x.csv\"\nchange = [{ step = 1, scale = 1 }]",
            "capacity.trace: given with `change`",
        ),
    ];
    for (text, want) in cases {
        let e = err(text, 100);
        assert!(e.starts_with(want), "{text}\n  gave: {e}\n  want: {want}");
    }
    let unknown = toml::from_str::<RawCapacity>("chnage = []").unwrap_err().to_string();
    assert!(unknown.contains("unknown field `chnage`"), "{unknown}");
}

/// A trace file in a fresh directory, read for a run of `steps` steps.
fn trace(body: &str, steps: u64) -> Result<CapacitySchedule> {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("aimd-capacity-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("trace.csv"), body).unwrap();
    let r = raw("trace = \"trace.csv\"").schedule(&resources(), steps, &dir);
    std::fs::remove_dir_all(&dir).unwrap();
    r
}

#[test]
fn a_trace_holds_each_row_from_its_step_and_skips_rows_that_repeat() {
    let s = trace(
        "step,RAM,CPU,disk\n0,32,20,25\n100,16,20,25\n150,16,20,25\n200,30,10,5\n",
        1_000,
    )
    .unwrap();
    assert_eq!(s.knots()[0].iter().map(|k| k.step).collect::<Vec<_>>(), [0, 100, 200]);
    let mut c = [0.0; 3];
    s.fill(&[32.0, 20.0, 25.0], 199, &mut c);
    assert_eq!(c, [16.0, 20.0, 25.0]);
    // The first row repeats C_j: no change; 100 changes RAM only; 200 all.
    assert_eq!(
        s.changes(&[32.0, 20.0, 25.0]).iter().map(|c| c.end).collect::<Vec<_>>(),
        [100, 200]
    );
}

#[test]
fn every_bad_trace_gets_an_error_naming_its_line_and_column() {
    let h = "step,RAM,CPU,disk\n";
    let long = format!("{h}0,{},1,1\n", "1".repeat(5_000));
    let cases: Vec<(String, &str)> = vec![
        (
            "step,RAM,disk,CPU\n0,1,1,1\n".into(),
            ":1: column 3: header is \"step,RAM,disk,CPU\"",
        ),
        ("step,RAM,CPU\n0,1,1\n".into(), ":1: column 4: header is"),
        (
            format!("{h}0,1,nan,1\n"),
            ":2: column 3 (CPU): NaN is not a finite capacity > 0",
        ),
        (
            format!("{h}0,1,1,inf\n"),
            ":2: column 4 (disk): inf is not a finite capacity > 0",
        ),
        (
            format!("{h}0,1,1,1\n5,-2,1,1\n"),
            ":3: column 2 (RAM): -2 is not a finite capacity > 0",
        ),
        (format!("{h}0,0,1,1\n"), ":2: column 2 (RAM): 0 is not"),
        (
            format!("{h}0,1,1,1\n9,1,1,2\n4,1,1,1\n"),
            ":4: column 1 (step): 4 does not follow 9",
        ),
        (
            format!("{h}3,1,1,1\n3,1,1,2\n"),
            ":3: column 1 (step): 3 does not follow 3",
        ),
        (format!("{h}0,1,1\n"), ":2: 3 fields, expected 4"),
        (format!("{h}-1,1,1,1\n"), ":2: column 1 (step): \"-1\" is not a step"),
        (format!("{h}0,1,x,1\n"), ":2: column 3 (CPU): \"x\" is not a number"),
        (
            format!("{h}0,1,1,1\n2000,1,1,1\n"),
            ":3: column 1 (step): 2000 is after the run's last step 1000",
        ),
        (h.to_string(), ":1: no rows"),
        (long, ":2: the line is longer than 4096 bytes"),
    ];
    for (body, want) in cases {
        let e = trace(&body, 1_000).unwrap_err().to_string();
        assert!(
            e.contains("trace.csv") && e.contains(want),
            "{body:.60}\n  gave: {e}\n  want: {want}"
        );
    }
    let missing = raw("trace = \"no-such-file.csv\"").schedule(&resources(), 10, Path::new("/nonexistent"));
    assert!(missing.unwrap_err().to_string().contains("no-such-file.csv"));
}

#[test]
fn a_trace_longer_than_the_bound_is_refused_before_it_is_held() {
    // Rows whose values all differ, one more than the bound allows for 3 resources.
    let rows = MAX_CAPACITY_KNOTS / 3 + 1;
    let mut body = String::with_capacity(rows * 16);
    body.push_str("step,RAM,CPU,disk\n");
    for k in 0..rows {
        body.push_str(&format!("{k},{},1,1\n", 1 + k % 2));
    }
    let e = trace(&body, u64::MAX).unwrap_err().to_string();
    assert!(e.contains("too long: more than 3333333 rows"), "{e:.200}");
}

#[test]
fn a_trace_file_larger_than_the_input_bound_is_refused_by_its_size() {
    // Under a 16 kB memory limit the input bound is 1 kB.
    let body = format!(
        "step,RAM,CPU,disk\n{}",
        (0..200).map(|k| format!("{k},1,1,1\n")).collect::<String>()
    );
    let e = crate::MemoryLimit::bytes(16 << 10)
        .scope(|| trace(&body, 1_000))
        .unwrap_err()
        .to_string();
    assert!(e.contains("too long: the file is longer than 1024 bytes"), "{e}");
}

#[test]
fn the_cursor_says_when_the_capacities_hold() {
    let s = Arc::new(
        CapacitySchedule::from_knots(
            vec![vec![jump(3, 4.0), jump(5, 4.0), ramp(8, 1.0)], vec![jump(6, 9.0)]],
            None,
        )
        .unwrap(),
    );
    let mut cursor = Cursor::new(s.clone(), vec![10.0, 3.0]);
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    let mut moved = Vec::new();
    for k in 0..12 {
        moved.push(cursor.fill(k, &mut a));
        s.fill(&[10.0, 3.0], k, &mut b);
        assert_eq!(a, b, "step {k}");
    }
    // Read at 0; then a jump at 3; the knot at 5 starts the ramp to 8 (every step moves);
    // the jump of resource 1 at 6 falls inside it; from 8 on nothing moves.
    assert_eq!(
        moved,
        [
            true, false, false, true, false, true, true, true, true, false, false, false
        ]
    );
}
