//! `veer bench bridge`: what the Rerun bridge costs, measured side by side in one run.
//!
//! 1. The scenario runs in this process without the bridge and with it (recording to an
//!    `.rrd` file), alternately, `--repeat` times each: wall and CPU time (all threads,
//!    Rerun's encoder included), and their ratio (target ≤ 1.3×).
//! 2. The messages of one run are captured, then fed to a bridge alone, `--repeat` times,
//!    the `.rrd` file written and flushed inside the timed span: the bridge's CPU per arm
//!    and step (target ≤ 10 µs).
//!
//! CPU time is the process's user + system time from `getrusage` (all threads, those that
//! ended included).

use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use protocol::{ArmCommand, ArmState, CameraDetections, CameraImage, Contacts, ControllerStatus, ObstacleSet};
use protocol::{Skeleton, TaskTargetMsg};

/// One message of a run, as the observer saw it.
enum Msg {
    Skeleton(Skeleton),
    Obstacles(ObstacleSet),
    Target(usize, TaskTargetMsg),
    State(usize, ArmState),
    Status(usize, ControllerStatus),
    Command(usize, ArmCommand),
    Contacts(Contacts),
    Camera(CameraDetections, Option<CameraImage>),
}

/// Keeps every message of a run, in order.
#[derive(Default)]
struct Capture {
    msgs: Vec<Msg>,
    gap_ns: Option<u64>,
}

impl scenario::Observer for Capture {
    fn skeleton(&mut self, m: &Skeleton) {
        self.msgs.push(Msg::Skeleton(m.clone()));
    }
    fn obstacles(&mut self, m: &ObstacleSet) {
        self.msgs.push(Msg::Obstacles(m.clone()));
    }
    fn target(&mut self, a: usize, m: &TaskTargetMsg) {
        self.msgs.push(Msg::Target(a, m.clone()));
    }
    fn state(&mut self, a: usize, m: &ArmState) {
        self.msgs.push(Msg::State(a, m.clone()));
    }
    fn status(&mut self, a: usize, m: &ControllerStatus) {
        self.msgs.push(Msg::Status(a, m.clone()));
    }
    fn command(&mut self, a: usize, m: &ArmCommand) {
        self.msgs.push(Msg::Command(a, m.clone()));
    }
    fn contacts(&mut self, m: &Contacts) {
        self.msgs.push(Msg::Contacts(m.clone()));
    }
    fn camera(&mut self, d: &CameraDetections, image: Option<&CameraImage>) {
        self.msgs.push(Msg::Camera(d.clone(), image.cloned()));
    }
    fn camera_image_gap_ns(&self) -> Option<u64> {
        self.gap_ns
    }
}

/// Feed `msgs` to `b` as an in-process run would.
fn feed(b: &mut viewer::Bridge, msgs: &[Msg]) -> Result<(), viewer::ViewerError> {
    for m in msgs {
        match m {
            Msg::Skeleton(m) => b.skeleton(m)?,
            Msg::Obstacles(m) => b.obstacles(m)?,
            Msg::Target(a, m) => b.target(*a, m)?,
            Msg::State(a, m) => b.state(*a, m)?,
            Msg::Status(a, m) => b.status(*a, m)?,
            Msg::Command(a, m) => b.command(*a, m)?,
            Msg::Contacts(m) => b.contacts(m)?,
            Msg::Camera(d, img) => {
                if let Some(i) = img {
                    b.camera_image(i)?;
                }
                b.camera_detections(d)?;
            }
        }
    }
    Ok(())
}

/// Wall and CPU time of `f` (s).
fn timed<T>(f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<(T, f64, f64)> {
    let (c0, t0) = (crate::bench_proc::cpu_s()?, Instant::now());
    let out = f()?;
    Ok((out, t0.elapsed().as_secs_f64(), crate::bench_proc::cpu_s()? - c0))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Run the benchmark on scenario `name`, `repeat` times each way, writing into `dir`.
pub fn bench_bridge(name: &str, repeat: usize, dir: &Path, params: &viewer::BridgeParams) -> anyhow::Result<()> {
    params.validate()?;
    let s = scenario::catalog::load(name)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let rrd = dir.join("bench-bridge.rrd");
    let sinks = viewer::sink::Sinks { save: Some(rrd.clone()), ..viewer::sink::Sinks::default() };
    let arms = scenario::build(&s)?.models.len();
    eprintln!("{name}: {} s simulated, {arms} arm(s), {} runs each way …", s.duration_s, repeat);

    // 1. The run with and without the bridge, alternately.
    let (mut wall0, mut cpu0, mut wall1, mut cpu1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut steps = 0usize;
    for k in 0..repeat {
        let (r, w, c) = timed(|| Ok(cell::inprocess::run(&s, |_| {})?))?;
        steps = r.metrics.steps;
        wall0.push(w);
        cpu0.push(c);
        let ((), w, c) = timed(|| {
            let bridge = viewer::run::open_bridge(&s, &sinks, params.clone())?;
            let mut obs = viewer::run::RunObserver { bridge, error: None };
            cell::inprocess::run_observed(&s, |_| {}, &mut obs)?;
            if let Some(e) = obs.error {
                return Err(anyhow::Error::new(e).context("the bridge"));
            }
            obs.bridge.flush()?;
            Ok(())
        })?;
        wall1.push(w);
        cpu1.push(c);
        eprintln!("  run {}: without {:.3} s, with {w:.3} s wall", k + 1, wall0[k]);
    }
    let rrd_mb = std::fs::metadata(&rrd).map(|m| m.len() as f64 / 1e6).unwrap_or(f64::NAN);
    let (w0, c0, w1, c1) = (median(wall0), median(cpu0), median(wall1), median(cpu1));

    // 2. The bridge alone, on the messages of one run.
    let mut cap = Capture { gap_ns: Some(200_000_000), ..Capture::default() };
    cell::inprocess::run_observed(&s, |_| {}, &mut cap)?;
    let states = cap.msgs.iter().filter(|m| matches!(m, Msg::State(..))).count() as f64;
    let (mut per_step, mut fixed, mut here) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeat {
        // What a bridge costs with no message: the recording opened, the blueprint and
        // styles sent, the file flushed.
        let ((), _, c0) = timed(|| {
            let mut b = viewer::run::open_bridge(&s, &sinks, params.clone())?;
            b.flush()?;
            Ok(())
        })?;
        fixed.push(c0);
        let t0 = crate::bench_proc::thread_cpu_s()?;
        let ((), _, c) = timed(|| {
            let mut b = viewer::run::open_bridge(&s, &sinks, params.clone())?;
            feed(&mut b, &cap.msgs)?;
            here.push((crate::bench_proc::thread_cpu_s()? - t0) / states * 1e6);
            b.flush()?;
            Ok(())
        })?;
        per_step.push((c - c0) / states * 1e6);
    }
    let bridge_us = median(per_step);
    let fixed_ms = median(fixed) * 1e3;
    let here_us = median(here);

    println!("{name}: {steps} steps × {arms} arm(s), {} messages; medians of {repeat} runs each", cap.msgs.len());
    println!("{:44} {:>10} {:>10}", "", "wall s", "CPU s");
    println!("{:44} {:>10.3} {:>10.3}", "in-process run, no bridge", w0, c0);
    println!("{:44} {:>10.3} {:>10.3}", format!("with the bridge (.rrd {rrd_mb:.1} MB)"), w1, c1);
    println!(
        "ratio with / without: wall {:.2}×, CPU {:.2}× (target ≤ 1.3×: {})",
        w1 / w0,
        c1 / c0,
        met(w1 / w0 <= 1.3)
    );
    println!(
        "bridge alone: {bridge_us:.1} µs CPU per arm and step (target ≤ 10 µs: {}), beside {fixed_ms:.0} ms to open \
         and close a recording",
        met(bridge_us <= 10.0)
    );
    println!("  of which {here_us:.1} µs on the calling thread (the rest: Rerun's batcher and encoder threads)");
    Ok(())
}

fn met(ok: bool) -> &'static str {
    if ok { "met" } else { "NOT met" }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
