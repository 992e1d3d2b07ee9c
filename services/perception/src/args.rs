//! The flags of `veer perceive` and their checks.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::{Context, anyhow};
use bus::ServiceArgs;
use clap::{Args, ValueEnum};

/// Where the person's skeletons come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    /// The scenario's `[human]` capture, if it has one.
    Scenario,
    /// A BVH motion capture (`--bvh FILE`).
    Bvh,
    /// JSON lines of an external body tracker (`--udp ADDR` or `--stdin`).
    SkeletonJson,
    /// RGB pose estimation (MediaPipe BlazePose) on `--camera SRC`: veer runs the camera
    /// sidecar (`tools/camera/pose_sidecar.py`, compiled in) with `--camera-python`.
    Camera,
}

/// `veer perceive`.
#[derive(Debug, Clone, Args)]
pub struct PerceiveArgs {
    /// The flags every scenario-driven service takes.
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Obstacle (and skeleton) publication rate in real time (Hz); targets follow every
    /// state.
    #[arg(long, default_value_t = 30.0)]
    pub obstacle_rate_hz: f64,
    /// Where the person comes from.
    #[arg(long, value_enum, default_value = "scenario")]
    pub source: SourceKind,
    /// The BVH file of `--source bvh`.
    #[arg(long, value_name = "FILE")]
    pub bvh: Option<PathBuf>,
    /// Capture seconds per cell second (`--source bvh`). Default the scenario's, else 1.
    #[arg(long)]
    pub speed: Option<f64>,
    /// Capture time at cell time 0 (s) (`--source bvh`).
    #[arg(long)]
    pub start_s: Option<f64>,
    /// Play the capture once (`--source bvh`); by default it loops.
    #[arg(long)]
    pub no_loop: bool,
    /// Receive skeleton-json datagrams on this address (`--source skeleton-json`), e.g.
    /// 127.0.0.1:7400.
    #[arg(long, value_name = "ADDR")]
    pub udp: Option<SocketAddr>,
    /// Read skeleton-json lines from standard input (`--source skeleton-json`).
    #[arg(long)]
    pub stdin: bool,
    /// What the camera sidecar reads (`--source camera`): a webcam index (`0`) or
    /// `/dev/videoN`, a video file, an image, or a folder of images.
    #[arg(long, value_name = "SRC")]
    pub camera: Option<String>,
    /// The Python with MediaPipe that runs the sidecar (`--source camera`); default
    /// `$VEER_CAMERA_PYTHON`, else `python3`. `tools/test` makes one in `.venv-camera/`.
    #[arg(long, value_name = "PYTHON")]
    pub camera_python: Option<PathBuf>,
    /// The obstacle camera's frames recorded instead of rendered (the scenario's `[camera]`
    /// sets the pipeline): a folder of PNG/JPEG colour or 16-bit PNG depth files, in name
    /// order, one every 1/--fps s of cell time; or an MCAP recording (`veer record`'s, or
    /// any with `foxglove.CompressedImage`/`RawImage` frames of one topic), each frame at its
    /// recorded time.
    #[arg(long, value_name = "DIR|FILE.mcap")]
    pub frames: Option<PathBuf>,
    /// Frames per second of a `--frames` folder (default the camera's `rate_hz`).
    #[arg(long, value_name = "HZ")]
    pub fps: Option<f64>,
    /// Start `--frames` over after the last one (by default the camera stops there: the
    /// obstacles age and the controllers stop the task).
    #[arg(long)]
    pub loop_frames: bool,
    /// The obstacle camera is this V4L2 webcam (MJPEG, e.g. /dev/video0) watching the
    /// table, with `--calibration` (a build with the `webcam` feature).
    #[arg(long, value_name = "DEVICE")]
    pub webcam: Option<PathBuf>,
    /// The obstacle camera is Kinect v1 number N (libfreenect's count, from 0), placed as
    /// the scenario's depth `[camera]` says (a build with the `kinect` feature).
    #[arg(long, value_name = "N")]
    pub kinect: Option<u32>,
    /// The table calibration of a real webcam (`veer calibrate`), for the scenario's table
    /// camera.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Publish the obstacle camera's frames (for the viewer and recordings) at most this
    /// often (Hz of cell time; 0: never). What the pipeline found goes with every frame.
    #[arg(long, default_value_t = 5.0)]
    pub image_rate_hz: f64,
}

/// The obstacle camera of `--frames`, `--webcam`, `--kinect` and `--calibration`, set up
/// on the scenario's.
pub(crate) fn camera_flags(
    args: &PerceiveArgs,
    s: &scenario::Scenario,
    source: &mut crate::ScenarioSource,
) -> anyhow::Result<()> {
    let folder = args.frames.as_ref().filter(|p| !is_mcap(p));
    if folder.is_none() && args.fps.is_some() {
        return Err(anyhow!("--fps belongs to --frames DIR (a recording's frames keep their times)"));
    }
    if args.frames.is_none() && args.loop_frames {
        return Err(anyhow!("--loop-frames belongs to --frames"));
    }
    let feeds = [args.frames.is_some(), args.webcam.is_some(), args.kinect.is_some()];
    if feeds.iter().filter(|&&f| f).count() > 1 {
        return Err(anyhow!("--frames, --webcam and --kinect are three cameras: give one"));
    }
    if !feeds.contains(&true) && args.calibration.is_none() {
        return Ok(());
    }
    let Some(cam) = source.camera() else {
        return Err(anyhow!(
            "--frames, --webcam, --kinect and --calibration need a scenario with a [camera] (its pipeline); {} has none",
            s.name
        ));
    };
    if let Some(path) = &args.calibration {
        let cal = vision::Calibration::load(path).with_context(|| format!("--calibration {}", path.display()))?;
        cam.set_calibration(cal).map_err(|e| anyhow!("--calibration {}: {e}", path.display()))?;
    }
    if let Some(path) = &args.frames {
        if is_mcap(path) {
            let frames = crate::frames::RecordedFrames::open(path, args.loop_frames).map_err(|e| anyhow!(e))?;
            tracing::info!(file = %path.display(), frames = frames.len(), topic = frames.topic(), "obstacle camera plays a recording");
            cam.play_recording(frames);
        } else {
            let rate = s.camera.as_ref().map_or(30.0, |c| c.rate_hz);
            let frames = crate::frames::FolderFrames::open(path, args.fps.unwrap_or(rate), args.loop_frames)
                .map_err(|e| anyhow!(e))?;
            tracing::info!(dir = %path.display(), frames = frames.len(), fps = frames.fps(), "obstacle camera plays recorded frames");
            cam.play_folder(frames);
        }
    }
    if let Some(device) = &args.webcam {
        if cam.kind() != scenario::camera::CameraKind::Table {
            return Err(anyhow!("--webcam is a table (colour) camera; {}'s [camera] is a depth camera", s.name));
        }
        if args.calibration.is_none() {
            return Err(anyhow!(
                "--webcam {} needs --calibration FILE: where the table is in its image (veer calibrate)",
                device.display()
            ));
        }
        cam.play_live(open_webcam(device)?);
    }
    if let Some(n) = args.kinect {
        if cam.kind() != scenario::camera::CameraKind::Depth {
            return Err(anyhow!("--kinect is a depth camera; {}'s [camera] is a table (colour) camera", s.name));
        }
        cam.play_live(open_kinect(n)?);
    }
    Ok(())
}

/// Whether `--frames` names a recording (a file) rather than a folder.
fn is_mcap(path: &std::path::Path) -> bool {
    path.is_file() || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

#[cfg(feature = "webcam")]
fn open_webcam(device: &std::path::Path) -> anyhow::Result<crate::live::LiveFrames> {
    crate::live::webcam(device).map_err(|e| anyhow!("--webcam: {e}"))
}

#[cfg(not(feature = "webcam"))]
fn open_webcam(device: &std::path::Path) -> anyhow::Result<crate::live::LiveFrames> {
    Err(anyhow!(
        "--webcam {}: this veer was built without webcams: cargo build --release --features webcam",
        device.display()
    ))
}

#[cfg(feature = "kinect")]
fn open_kinect(n: u32) -> anyhow::Result<crate::live::LiveFrames> {
    crate::live::kinect(n).map_err(|e| anyhow!("--kinect {n}: {e}"))
}

#[cfg(not(feature = "kinect"))]
fn open_kinect(n: u32) -> anyhow::Result<crate::live::LiveFrames> {
    Err(anyhow!(
        "--kinect {n}: this veer was built without the Kinect: install libfreenect-dev, then cargo build --release --features kinect"
    ))
}

/// `--speed` etc. without `--source bvh` are mistakes, said so.
pub(crate) fn check_flags(args: &PerceiveArgs) -> anyhow::Result<()> {
    let bvh_flags = args.bvh.is_some() || args.speed.is_some() || args.start_s.is_some() || args.no_loop;
    if bvh_flags && args.source != SourceKind::Bvh {
        return Err(anyhow!("--bvh, --speed, --start-s and --no-loop belong to --source bvh"));
    }
    if (args.udp.is_some() || args.stdin) && args.source != SourceKind::SkeletonJson {
        return Err(anyhow!("--udp and --stdin belong to --source skeleton-json"));
    }
    if (args.camera.is_some() || args.camera_python.is_some()) && args.source != SourceKind::Camera {
        return Err(anyhow!("--camera and --camera-python belong to --source camera"));
    }
    Ok(())
}

/// The capture of `--source bvh`, read with context.
pub(crate) fn read_bvh(path: &std::path::Path) -> anyhow::Result<human::Bvh> {
    let text = std::fs::read_to_string(path).with_context(|| format!("--bvh {}", path.display()))?;
    human::Bvh::parse(&text).with_context(|| format!("--bvh {}", path.display()))
}
