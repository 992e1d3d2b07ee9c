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
