//! `veer bench`: bad flags are refused with the value named; the clock probe and the
//! camera latency bench report (what they measure is in BENCHMARKS.md, not asserted here).

use crate::common;
use crate::common::shared;
fn veer(args: &[&str]) -> std::process::Output {
    common::veer().args(args).output().unwrap()
}

#[test]
fn bad_flags_exit_2_naming_the_value() {
    let _machine = shared();
    for (args, needle) in [
        (&["bench", "clock", "--rate-hz", "nan"][..], "--rate-hz NaN"),
        (&["bench", "loop", "--rate-hz", "0"][..], "--rate-hz 0"),
        (&["bench", "loop", "--duration-s=-1"][..], "--duration-s -1"),
        (&["bench", "camera", "--rate-hz", "inf"][..], "--rate-hz inf"),
        (
            &["bench", "loop", "--connect", "tcp/10.0.0.1:7447", "--view", "x.rrd"][..],
            "with --connect the cell's services run elsewhere",
        ),
        (&["bench", "loop", "--zenoh-cfg", "lowlatency"][..], "--zenoh-cfg \"lowlatency\" is not KEY:VALUE"),
        (&["bench", "cells", "--cells", "4,2"][..], "counts from 1 to 64, increasing"),
        (&["bench", "cells", "--cells", "x"][..], "\"x\" is not a count"),
        (&["bench", "bridge", "--repeat", "0"][..], "--repeat 0 is invalid"),
        (&["bench", "bridge", "--batch-period-s=-1"][..], "`batch_period_s` = -1"),
        (&["bench", "bridge", "--scene-rate-hz", "nan"][..], "`scene_rate_hz` = NaN"),
        (&["bench", "bridge", "--scenario", "no-such-scenario"][..], "no-such-scenario"),
        (&["bench", "scenarios", "no-such-scenario"][..], "no-such-scenario"),
        (&["bench", "scenarios", "--repeat", "1000"][..], "--repeat 1000 is invalid"),
        (
            &["bench", "plot-scaling", "--criterion", "/nonexistent/criterion"][..],
            "run `cargo bench -p avoidance --bench scaling` first",
        ),
    ] {
        let out = veer(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn the_clock_probe_reports_lateness_and_counts() {
    let _machine = shared();
    let out = veer(&["bench", "clock", "--rate-hz", "200", "--duration-s", "0.25"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("wake-up lateness at 200 Hz: p50"), "{text}");
    assert!(text.contains(" of 50;"), "50 deadlines counted: {text}");
}

#[test]
fn the_loop_bench_measures_the_floor_zenoh_and_the_loop_in_one_run() {
    let _machine = shared();
    for extra in [&[][..], &["--local-path", "off"][..]] {
        let out = veer(&[&["bench", "loop", "--rate-hz", "500", "--duration-s", "1"][..], extra].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{extra:?}: {err}");
        let text = String::from_utf8_lossy(&out.stdout);
        // Each row: the label, p50, p99, max (µs), samples, p50 and p99 over the floor's.
        for label in ["floor: Unix socket ping-pong", "raw Zenoh round trip", "loop: state published"] {
            let line = text.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no {label:?}: {text}"));
            let f: Vec<f64> = line.split_whitespace().rev().take(6).filter_map(|x| x.parse().ok()).collect();
            assert_eq!(f.len(), 6, "{line}");
            let (r99, r50, samples, p99, p50) = (f[0], f[1], f[2], f[4], f[5]);
            assert!(samples >= 450.0, "{extra:?} {label}: {samples} of 500 answered: {text}");
            assert!(p50 > 0.0 && p99 >= p50 && r50 > 0.0 && r99 > 0.0, "{line}");
            if label.starts_with("floor") {
                assert_eq!((r50, r99), (1.0, 1.0), "{line}");
            }
        }
        assert!(text.contains("targets: loop p50 ≤ 3× the floor's"), "{text}");
    }
}

#[test]
fn the_cells_bench_runs_cells_on_one_router_and_reads_each_simulators_report() {
    let _machine = shared();
    let out = common::tmp("bench", "cells");
    let o = out.to_string_lossy().to_string();
    let run = veer(&["bench", "cells", "--cells", "1,2", "--duration-s", "2", "--out", &o, "--keep-going"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let text = String::from_utf8_lossy(&run.stdout);
    // A row per count: cells, worst and mean answered, p50, p99, CPU per cell …
    for n in ["1", "2"] {
        let row = text.lines().find(|l| l.starts_with(&format!("| {n} |"))).unwrap_or_else(|| panic!("{text}"));
        let f: Vec<&str> = row.split('|').map(str::trim).collect();
        let pct = |s: &str| s.trim_end_matches(" %").parse::<f64>().unwrap();
        assert!(pct(f[2]) > 50.0 && pct(f[2]) <= 100.0 && pct(f[3]) >= pct(f[2]), "{row}");
        let us = |s: &str| s.trim_end_matches(" µs").parse::<f64>().unwrap();
        assert!(us(f[4]) > 0.0 && us(f[5]) >= us(f[4]), "{row}");
    }
    assert!(text.contains("target: ≥ 8 cells"), "{text}");
    // Each simulator's own report: both arms of the dual cell, their loop timed.
    let dirs: Vec<_> = std::fs::read_dir(out.join("n2")).unwrap().filter_map(|e| e.ok()).map(|e| e.path()).collect();
    let reports: Vec<serde_json::Value> = dirs
        .iter()
        .filter(|d| d.is_dir())
        .map(|d| serde_json::from_str(&std::fs::read_to_string(d.join("realtime.json")).unwrap()).unwrap())
        .collect();
    assert_eq!(reports.len(), 2, "{dirs:?}");
    for r in &reports {
        let arms = r["arms"].as_array().unwrap();
        assert_eq!(arms.len(), 2, "{r}");
        for a in arms {
            assert!(a["timed"].as_u64().unwrap() > 500, "{a}");
            assert!(a["loop_p50_us"].as_f64().unwrap() > 0.0, "{a}");
        }
        assert!(r["cpu_s"].as_f64().unwrap() > 0.0, "{r}");
    }
    for png in ["cells-missed.png", "cells-loop.png", "cells-cpu.png"] {
        assert!(std::fs::metadata(out.join(png)).unwrap().len() > 1000, "{png}");
    }
}

#[test]
fn the_camera_bench_follows_frames_to_commands() {
    let _machine = shared();
    let out = veer(&["bench", "camera", "--duration-s", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    // Every line: the label, p50, p99, max (ms) and how many frames were followed.
    let frames = |label: &str| -> usize {
        let line = text.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no {label:?} in {text}"));
        line.split_whitespace().last().unwrap().parse().unwrap()
    };
    // One second at 30 frames/s: most frames reach the controller (the first may be taken
    // before the measurement starts).
    assert!(frames("frame taken → its obstacles received") >= 25, "{text}");
    assert!(frames("frame taken → command avoiding them") >= 25, "{text}");
    assert!(text.contains("obstacles in the controller's set at most 3"), "{text}");
    let no_camera = veer(&["bench", "camera", "--scenario", "fig4a-ex", "--duration-s", "1"]);
    assert!(String::from_utf8_lossy(&no_camera.stderr).contains("fig4a-ex has no [camera]"));
}

#[test]
fn the_ros2_bench_times_the_gateway_inside_the_loop() {
    let _machine = shared();
    let out = veer(&["bench", "ros2", "--duration-s", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    // One second at 400 Hz: the states answered while the arm measured.
    let head = text.lines().find(|l| l.starts_with("veer bench ros2")).unwrap_or_else(|| panic!("{text}"));
    let states: usize = head.split_whitespace().rev().nth(2).unwrap().parse().unwrap();
    assert!((300..=420).contains(&states), "{states} answered states in 1 s at 400 Hz: {text}");
    // Every row: p50 ≤ p99, and the gateway's work is the whole minus the loop inside it.
    let p50 = |label: &str| -> (f64, f64) {
        let line = text.lines().find(|l| l.contains(label)).unwrap_or_else(|| panic!("no {label:?} in {text}"));
        // The figures follow the last " p50 " (the label may hold numbers of its own).
        let figures = &line[line.rfind(" p50 ").unwrap_or_else(|| panic!("{line}"))..];
        let f: Vec<f64> = figures.split_whitespace().filter_map(|w| w.parse().ok()).collect();
        assert!(f.len() >= 3 && f[0] <= f[1], "{line}");
        (f[0], f[1])
    };
    let (whole, _) = p50("joint state received → ROS command published");
    let (inner, _) = p50("of which veer's loop");
    let (own, _) = p50("the gateway's own work");
    assert!(own > 0.0 && inner > 0.0 && inner < whole, "{text}");
    p50("as the arm sees it");
    let torque = veer(&["bench", "ros2", "--scenario", "fig10-tf", "--duration-s", "1"]);
    assert!(String::from_utf8_lossy(&torque.stderr).contains("one-arm, velocity-level scenario"), "{torque:?}");
}

#[test]
fn the_scenario_throughput_and_the_bridge_bench_report_their_figures() {
    let _machine = shared();
    let out = veer(&["bench", "scenarios", "fig4a-ex", "--repeat", "1"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = text.lines().find(|l| l.starts_with("fig4a-ex")).unwrap_or_else(|| panic!("{text}"));
    let rate: f64 = line.split_whitespace().last().unwrap().parse().unwrap();
    assert!(rate > 1.0, "fig4a-ex runs faster than real time in process: {line}");
    let dir = common::tmp("bench", "bridge");
    let out = common::veer()
        .args(["bench", "bridge", "--scenario", "fig4a-ex", "--repeat", "1", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("ratio with / without: wall") && text.contains("µs CPU per arm and step"), "{text}");
    assert!(dir.join("bench-bridge.rrd").exists(), "the recording was written");
}
