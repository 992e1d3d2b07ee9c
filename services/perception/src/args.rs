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
    /// The obstacle camera's frames from a folder instead of rendered (the scenario's
    /// `[camera]` sets the pipeline): PNG/JPEG colour or 16-bit PNG depth files, in name
    /// order, one every 1/--fps s of cell time.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Frames per second of `--frames` (default the camera's `rate_hz`).
    #[arg(long, value_name = "HZ")]
    pub fps: Option<f64>,
    /// Start `--frames` over after the last one (by default the camera stops there: the
    /// obstacles age and the controllers stop the task).
    #[arg(long)]
    pub loop_frames: bool,
    /// The table calibration of a real webcam (`veer calibrate`), for the scenario's table
    /// camera.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Publish the obstacle camera's frames (for the viewer and recordings) at most this
    /// often (Hz of cell time; 0: never). What the pipeline found goes with every frame.
    #[arg(long, default_value_t = 5.0)]
    pub image_rate_hz: f64,
}

/// The obstacle camera of `--frames` and `--calibration`, set up on the scenario's.
pub(crate) fn camera_flags(
    args: &PerceiveArgs,
    s: &scenario::Scenario,
    source: &mut crate::ScenarioSource,
) -> anyhow::Result<()> {
    if args.frames.is_none() && (args.fps.is_some() || args.loop_frames) {
        return Err(anyhow!("--fps and --loop-frames belong to --frames DIR"));
    }
    if args.frames.is_none() && args.calibration.is_none() {
        return Ok(());
    }
    let Some(cam) = source.camera() else {
        return Err(anyhow!(
            "--frames and --calibration need a scenario with a [camera] (its pipeline); {} has none",
            s.name
        ));
    };
    if let Some(path) = &args.calibration {
        let cal = vision::Calibration::load(path).with_context(|| format!("--calibration {}", path.display()))?;
        cam.set_calibration(cal).map_err(|e| anyhow!("--calibration {}: {e}", path.display()))?;
    }
    if let Some(dir) = &args.frames {
        let rate = s.camera.as_ref().map_or(30.0, |c| c.rate_hz);
        let frames = crate::frames::FolderFrames::open(dir, args.fps.unwrap_or(rate), args.loop_frames)
            .map_err(|e| anyhow!(e))?;
        tracing::info!(dir = %dir.display(), frames = frames.len(), fps = frames.fps(), "obstacle camera plays recorded frames");
        cam.play_folder(frames);
    }
    Ok(())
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
