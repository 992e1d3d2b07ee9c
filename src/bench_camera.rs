//! `veer bench camera`: frame-to-command latency through the bus. This process is the
//! simulator (states at the control rate, commands applied, on loopback); perception and
//! the controller are separate processes, as deployed. Perception's camera plays frames
//! made here beforehand from the scenario's own camera, in the form its device hands them
//! over (by default JPEG files as a webcam sends MJPEG and raw 16-bit depth as a Kinect's,
//! from an MCAP recording; `--frames-encoding` chooses raw RGB8 or PNG depth instead; the
//! arms at rest, and held there: commands are received, not applied), so
//! each frame is read or converted, decoded and run through the pipeline as a device's
//! would be. A frame is taken on the first state at or after its time; its
//! obstacles carry the frame's stamp (a folder's frame: that state's; a recording's: its
//! own, which that state follows within a period), and the controller reports the stamp of
//! the set each step avoided (`ControllerStatus::obstacles_stamp_ns`). So, all on this process's clock:
//!
//! - *frame → obstacles*: the triggering state sent → the frame's obstacle set received
//!   (the pipeline, publish; a recorded frame is read and decoded ahead, on the frame
//!   source's thread, as a device's capture thread decodes its frames);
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
/// obstacles at each frame's time, the arms at rest), as a device hands them over: `raw`
/// frames (RGB8, as a webcam's uncompressed mode once converted; 16-bit depth, as a
/// Kinect's) in an MCAP recording (`frames.mcap`), or files (JPEG, as a webcam's MJPEG;
/// 16-bit PNG depth); by default JPEG colour and raw depth. What `--frames` takes, the
/// frame rate and the kind.
fn make_frames(
    s: &scenario::Scenario,
    setup: &scenario::Setup,
    dir: &std::path::Path,
    span_s: f64,
    raw: Option<bool>,
) -> anyhow::Result<(String, f64, &'static str)> {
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
    let mcap = dir.join("frames.mcap");
    let mut recording: Option<recording::McapRecorder> = None;
    let key = protocol::cell::CAMERA_IMAGE.topic("bench").key().to_string();
    let file = |name: String, bytes: Vec<u8>| {
        std::fs::write(dir.join(name), bytes).with_context(|| format!("writing frames into {}", dir.display()))
    };
    for k in 0..n {
        let t = k as f64 / spec.rate_hz;
        let stamp_ns = protocol::ns_of_s(t);
        let img = match cam.render(&source.script(t)) {
            perception::Frame::Color(img) if raw == Some(true) => {
                kind = "raw RGB8 colour";
                let size = [img.width(), img.height()];
                protocol::CameraImage::new(stamp_ns, "bench", protocol::ImageEncoding::Rgb8, size, img.into_raw())
            }
            perception::Frame::Color(img) => {
                kind = "JPEG colour";
                file(format!("frame-{k:04}.jpg"), vision::frame::encode_jpeg(&img, 90)?)?;
                continue;
            }
            perception::Frame::Depth(d) if raw == Some(false) => {
                kind = "16-bit PNG depth";
                file(format!("frame-{k:04}.png"), vision::frame::encode_depth(&d)?)?;
                continue;
            }
            perception::Frame::Depth(d) => {
                kind = "raw 16-bit depth";
                let size = [d.width_px, d.height_px];
                protocol::CameraImage::new(stamp_ns, "bench", protocol::ImageEncoding::Mono16, size, d.to_le_bytes())
            }
        };
        let w = match &mut recording {
            Some(w) => w,
            None => recording.insert(recording::McapRecorder::create_with(
                &mcap,
                recording::WriteOptions { sync: false, ..Default::default() },
            )?),
        };
        w.write(
            &key,
            <protocol::CameraImage as protocol::Message>::TYPE_NAME,
            stamp_ns,
            stamp_ns,
            &protocol::encode(&img),
        )?;
    }
    let frames = match recording {
        Some(w) => {
            w.finish()?;
            mcap
        }
        None => dir.to_path_buf(),
    };
    Ok((frames.to_string_lossy().to_string(), spec.rate_hz, kind))
}

/// Run the benchmark.
pub fn bench_camera(
    rate_hz: f64,
    duration_s: f64,
    scenario_name: &str,
    encoding: perception::params::ImageCoding,
    frames_encoding: Option<perception::params::ImageCoding>,
) -> anyhow::Result<()> {
    let s = scenario::catalog::load(scenario_name)?;
    let setup = scenario::build(&s)?;
    let frames_dir = std::env::temp_dir().join(format!("veer-bench-camera-{}", std::process::id()));
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("creating {}", frames_dir.display()))?;
    // Frames for the whole run and the warm-up: a loop would make the obstacles jump.
    let (frames, fps, kind) = make_frames(
        &s,
        &setup,
        &frames_dir,
        duration_s + 2.0,
        frames_encoding.map(|e| e == perception::params::ImageCoding::Raw),
    )?;
    let result = measure(rate_hz, duration_s, &s, setup, &frames, (fps, kind), encoding);
    let _ = std::fs::remove_dir_all(&frames_dir);
    result
}

fn measure(
    rate_hz: f64,
    duration_s: f64,
    s: &scenario::Scenario,
    setup: scenario::Setup,
    frames: &str,
    (fps, kind): (f64, &'static str),
    encoding: perception::params::ImageCoding,
) -> anyhow::Result<()> {
    let encoding_flag = match encoding {
        perception::params::ImageCoding::Compressed => "compressed",
        perception::params::ImageCoding::Raw => "raw",
    };
    let names = setup.arm_names();
    let cell = format!("bench{}", std::process::id());
    let scenario_name = s.name.clone();
    let substeps = s.substeps;
    let frames = frames.to_string();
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
            "--image-encoding",
            encoding_flag,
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
        // The frames as a viewer or recorder of this host gets them: when each came, its
        // size, and whether it was in shared memory (mapped, not received through a socket).
        let (img_tx, img_rx) = mpsc::channel();
        let _img_sub = hub
            .session()
            .declare_subscriber(cell::CAMERA_IMAGE.topic(&cell).key().to_string())
            .callback(move |sample| {
                let p = sample.payload();
                let _ = img_tx.send((Instant::now(), p.len(), p.as_shm().is_some()));
            })
            .await
            .map_err(|e| anyhow!("subscribing to the camera's frames: {e}"))?;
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
            while cmd_rx.try_recv().is_ok()
                || status_rx.try_recv().is_ok()
                || obs_rx.try_recv().is_ok()
                || img_rx.try_recv().is_ok()
            {}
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
            let period_ns = (1e9 / rate_hz).ceil() as u64;
            let latency_ms = |arrivals: &BTreeMap<u64, Instant>| -> Vec<f64> {
                arrivals
                    .iter()
                    // A set's stamp is its frame's time: the triggering state's for a folder,
                    // the recording's for an MCAP (the state at or after it took the frame).
                    .filter_map(|(stamp, at)| {
                        let (state, s) = sent.range(stamp..).next()?;
                        (state - stamp < period_ns).then(|| at.duration_since(*s).as_secs_f64() * 1e3)
                    })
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
            let images: Vec<(Instant, usize, bool)> = img_rx.try_iter().collect();
            let in_shm = images.iter().filter(|i| i.2).count();
            let mean_kb = images.iter().map(|i| i.1 as f64).sum::<f64>() / images.len().max(1) as f64 / 1e3;
            println!(
                "images to this process ({encoding_flag}): {} of {mean_kb:.0} kB on average, {in_shm} of them in shared memory",
                images.len()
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
