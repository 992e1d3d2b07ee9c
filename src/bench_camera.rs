//! `veer bench camera`: frame-to-command latency through the bus. This process is the
//! simulator (states at the control rate, commands applied, on loopback); perception and
//! the controller are separate processes, as deployed. Perception's camera plays frames
//! made here beforehand from the scenario's own camera (JPEG colour as a webcam sends, or
//! 16-bit PNG depth; the arms at rest, and held there: commands are received, not applied),
//! so each frame is read, decoded and run through the pipeline as a device's would be. A frame is taken on the first state at or after its time; its
//! obstacles carry that state's stamp, and the controller reports the stamp of the set each
//! step avoided (`ControllerStatus::obstacles_stamp_ns`). So, all on this process's clock:
//!
//! - *frame → obstacles*: the triggering state sent → the frame's obstacle set received
//!   (read, decode, pipeline, publish);
//! - *frame → command*: the triggering state sent → the first command (its status) whose
//!   step avoided that set (plus the controller waiting for the next state: up to a period).

use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use protocol::{arm, cell};

use crate::bench_proc::{child, stats};
use simulator::pacer::{AfterStall, Pacer};

/// Write the frames of `s`'s camera for `span_s` seconds into `dir` (the scripted
/// obstacles at each frame's time, the arms at rest); their frame rate and kind.
fn make_frames(
    s: &scenario::Scenario,
    setup: &scenario::Setup,
    dir: &std::path::Path,
    span_s: f64,
) -> anyhow::Result<(f64, &'static str)> {
    let spec = s
        .camera
        .as_ref()
        .ok_or_else(|| anyhow!("{} has no [camera]: take fig15-camera, fig19-vf-3-camera or dual-lwr-depth", s.name))?;
    let source = perception::Scene::of(s, setup).map_err(|e| anyhow!(e))?;
    let mut cam = perception::CameraCell::of(spec, &setup.models).map_err(|e| anyhow!(e))?;
    for (a, arm) in setup.world.arms.iter().enumerate() {
        cam.set_state(a, arm.state.q.as_slice());
    }
    let n = (span_s * spec.rate_hz).ceil().max(1.0) as usize;
    eprintln!("making {n} frames of {}'s camera in {} …", s.name, dir.display());
    let mut kind = "";
    for k in 0..n {
        let t = k as f64 / spec.rate_hz;
        let (name, bytes) = match cam.render(&source.script(t)) {
            perception::Frame::Color(img) => {
                kind = "JPEG colour";
                (format!("frame-{k:04}.jpg"), vision::frame::encode_jpeg(&img, 90)?)
            }
            perception::Frame::Depth(d) => {
                kind = "16-bit PNG depth";
                (format!("frame-{k:04}.png"), vision::frame::encode_depth(&d)?)
            }
        };
        std::fs::write(dir.join(name), bytes).with_context(|| format!("writing frames into {}", dir.display()))?;
    }
    Ok((spec.rate_hz, kind))
}

/// Run the benchmark.
pub fn bench_camera(rate_hz: f64, duration_s: f64, scenario_name: &str) -> anyhow::Result<()> {
    let s = scenario::catalog::load(scenario_name)?;
    let setup = scenario::build(&s)?;
    let frames_dir = std::env::temp_dir().join(format!("veer-bench-camera-{}", std::process::id()));
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("creating {}", frames_dir.display()))?;
    // Frames for the whole run and the warm-up: a loop would make the obstacles jump.
    let (fps, kind) = make_frames(&s, &setup, &frames_dir, duration_s + 2.0)?;
    let result = measure(rate_hz, duration_s, &s, setup, &frames_dir, (fps, kind));
    let _ = std::fs::remove_dir_all(&frames_dir);
    result
}

fn measure(
    rate_hz: f64,
    duration_s: f64,
    s: &scenario::Scenario,
    setup: scenario::Setup,
    frames_dir: &std::path::Path,
    (fps, kind): (f64, &'static str),
) -> anyhow::Result<()> {
    let names = setup.arm_names();
    let cell = format!("bench{}", std::process::id());
    let scenario_name = s.name.clone();
    let substeps = s.substeps;
    let frames = frames_dir.to_string_lossy().to_string();
    crate::runtime_anyhow(async move {
        // On a free loopback port (another tried if the kernel's pick is taken first).
        let (hub, ep) = bus::open_on_free_port(&bus::BusArgs { cell: cell.clone(), ..bus::BusArgs::default() }).await?;
        let _control = child(&["control", "--scenario", &scenario_name, "--connect", &ep, "--cell", &cell])?;
        let _perceive = child(&[
            "perceive",
            "--scenario",
            &scenario_name,
            "--frames",
            &frames,
            "--loop-frames",
            "--connect",
            &ep,
            "--cell",
            &cell,
        ])?;
        let mut core = simulator::SimCore::new(setup.world, rate_hz, substeps);
        let mut state_pubs = Vec::new();
        for n in &names {
            state_pubs.push(hub.publisher(&arm::STATE.topic(&cell, n)).await?);
        }
        let (cmd_tx, cmd_rx) = mpsc::channel();
        let _cmd_sub = hub
            .on_control(&arm::COMMAND.topic(&cell, &names[0]), move |c: protocol::ArmCommand, _: &bus::Drops| {
                let _ = cmd_tx.send(c);
            })
            .await?;
        let (status_tx, status_rx) = mpsc::channel();
        let _status_sub = hub
            .on_message(&arm::STATUS.topic(&cell, &names[0]), move |st: protocol::ControllerStatus, _: &bus::Drops| {
                let _ = status_tx.send((st.obstacles_stamp_ns, st.obstacles, Instant::now()));
            })
            .await?;
        let (obs_tx, obs_rx) = mpsc::channel();
        let _obs_sub = hub
            .on_message(&cell::OBSTACLES.topic(&cell), move |o: protocol::ObstacleSet, _: &bus::Drops| {
                let _ = obs_tx.send((o.stamp_ns, Instant::now()));
            })
            .await?;
        let steps = (duration_s * rate_hz).round() as u64;
        tokio::task::spawn_blocking(move || -> anyhow::Result<()> {
            eprintln!("waiting for the controller and perception processes …");
            let warm = Instant::now();
            loop {
                for (a, p) in state_pubs.iter().enumerate() {
                    p.put_blocking(&core.state(a))?;
                }
                if cmd_rx.recv_timeout(Duration::from_millis(100)).is_ok() && obs_rx.try_recv().is_ok() {
                    break;
                }
                if warm.elapsed() > Duration::from_secs(30) {
                    return Err(anyhow!("the controller or perception did not answer within 30 s"));
                }
            }
            // What came during the warm-up is not measured.
            std::thread::sleep(Duration::from_millis(200));
            while cmd_rx.try_recv().is_ok() || status_rx.try_recv().is_ok() || obs_rx.try_recv().is_ok() {}
            eprintln!(
                "camera: {steps} states at {rate_hz} Hz for {duration_s} s, {} {kind} frames at {fps} Hz",
                (duration_s * fps).floor()
            );
            let period = Duration::from_secs_f64(1.0 / rate_hz);
            let mut sent: BTreeMap<u64, Instant> = BTreeMap::new();
            // The simulator's pacer, keeping its schedule: a stall shows in the figures.
            let mut pacer = Pacer::new(AfterStall::Keep);
            for _ in 0..steps {
                pacer.wait(period);
                let stamp = core.state(0).stamp_ns;
                sent.insert(stamp, Instant::now());
                for (a, p) in state_pubs.iter().enumerate() {
                    p.put_blocking(&core.state(a))?;
                }
                // Wait for this state's command, but do not apply it: the arms stay held
                // where the frames show them (a moving arm would leave its image behind as
                // an obstacle the self-filter does not know).
                let _ = cmd_rx.recv_timeout(Duration::from_millis(20));
                while cmd_rx.try_recv().is_ok() {}
                core.step()?;
            }
            std::thread::sleep(Duration::from_millis(200));
            let first = |rx: &mpsc::Receiver<(u64, Instant)>| {
                let mut at: BTreeMap<u64, Instant> = BTreeMap::new();
                while let Ok((stamp, t)) = rx.try_recv() {
                    at.entry(stamp).or_insert(t);
                }
                at
            };
            let obstacles = first(&obs_rx);
            let mut commands: BTreeMap<u64, Instant> = BTreeMap::new();
            let mut seen_max = 0;
            while let Ok((stamp, n, t)) = status_rx.try_recv() {
                commands.entry(stamp).or_insert(t);
                seen_max = seen_max.max(n);
            }
            let latency_ms = |arrivals: &BTreeMap<u64, Instant>| -> Vec<f64> {
                arrivals
                    .iter()
                    .filter_map(|(stamp, at)| sent.get(stamp).map(|s| at.duration_since(*s).as_secs_f64() * 1e3))
                    .collect()
            };
            let (to_obstacles, to_command) = (latency_ms(&obstacles), latency_ms(&commands));
            let expected = (duration_s * fps).floor() as usize;
            println!("{:46} {:>8} {:>8} {:>8} {:>7}", "", "p50 ms", "p99 ms", "max ms", "frames");
            for (what, v) in [
                ("frame taken → its obstacles received", &to_obstacles),
                ("frame taken → command avoiding them", &to_command),
            ] {
                let (p50, p99, max) = stats(v.clone());
                println!("{what:46} {p50:>8.2} {p99:>8.2} {max:>8.2} {:>7}", v.len());
            }
            println!(
                "frames expected {expected}; obstacles in the controller's set at most {seen_max}; \
                 the paper's camera needed up to 40 ms for the obstacles"
            );
            if to_command.is_empty() {
                return Err(anyhow!("no command reported avoiding a camera frame's obstacles"));
            }
            Ok(())
        })
        .await
        .context("benchmark thread")?
    })
}
