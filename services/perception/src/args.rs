//! The flags of `veer perceive`, checked and mapped onto a [`PerceiveConfig`]
//! ([`PerceiveArgs::config`]): a flag that belongs to another is said so before anything is
//! opened. What the configuration opens (files, devices, the sidecar) is `setup`'s.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::anyhow;
use bus::ServiceArgs;
use clap::{Args, ValueEnum};

use crate::params::{FramesFrom, PerceiveConfig, PersonSource};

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
    #[arg(long, default_value_t = PerceiveConfig::DEFAULT.obstacle_rate_hz)]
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
    /// The obstacle camera is this ROS 2 `sensor_msgs/msg/PointCloud2` topic (xyz float32,
    /// over rmw_zenoh; the cloud's frame is the scenario's `[camera]` `cloud_frame`, by
    /// default its optical frame), through the scenario's depth pipeline.
    #[arg(long, value_name = "TOPIC")]
    pub ros2_cloud: Option<String>,
    /// The obstacle camera is this ROS 2 `sensor_msgs/msg/Image` topic (rgb8, bgr8) or its
    /// `<topic>/compressed` (`CompressedImage`, JPEG or PNG), through the scenario's table
    /// pipeline (with --calibration for a real camera).
    #[arg(long, value_name = "TOPIC")]
    pub ros2_image: Option<String>,
    /// The ROS domain of --ros2-cloud and --ros2-image. Default: `ROS_DOMAIN_ID`, else 0.
    #[arg(long, value_name = "ID")]
    pub ros2_domain: Option<u32>,
    /// The table calibration of a real webcam (`veer calibrate`), for the scenario's table
    /// camera.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Publish the obstacle camera's frames (for the viewer and recordings) at most this
    /// often (Hz of cell time; 0: never). What the pipeline found goes with every frame.
    #[arg(long, default_value_t = PerceiveConfig::DEFAULT.image_rate_hz)]
    pub image_rate_hz: f64,
    /// How those frames are sent: `compressed` (JPEG colour, 16-bit PNG depth) or `raw`
    /// (RGB8, 16-bit depth: no encoding; for a viewer or recorder on this host, through
    /// shared memory).
    #[arg(long, value_enum, default_value = "compressed")]
    pub image_encoding: crate::params::ImageCoding,
}

impl PerceiveArgs {
    /// The configuration these flags give, or the flag that belongs to another (`--speed`
    /// without `--source bvh`, two cameras, a webcam without its calibration, …).
    pub fn config(&self) -> anyhow::Result<PerceiveConfig> {
        let bvh_flags = self.bvh.is_some() || self.speed.is_some() || self.start_s.is_some() || self.no_loop;
        if bvh_flags && self.source != SourceKind::Bvh {
            return Err(anyhow!("--bvh, --speed, --start-s and --no-loop belong to --source bvh"));
        }
        if (self.udp.is_some() || self.stdin) && self.source != SourceKind::SkeletonJson {
            return Err(anyhow!("--udp and --stdin belong to --source skeleton-json"));
        }
        if (self.camera.is_some() || self.camera_python.is_some()) && self.source != SourceKind::Camera {
            return Err(anyhow!("--camera and --camera-python belong to --source camera"));
        }
        let person = match self.source {
            SourceKind::Scenario => PersonSource::Scenario,
            SourceKind::Bvh => PersonSource::Bvh {
                path: self.bvh.clone().ok_or_else(|| anyhow!("--source bvh needs --bvh FILE"))?,
                speed: self.speed,
                start_s: self.start_s,
                once: self.no_loop,
            },
            SourceKind::SkeletonJson => match (self.udp, self.stdin) {
                (Some(a), false) => PersonSource::Udp(a),
                (None, true) => PersonSource::Stdin,
                _ => return Err(anyhow!("--source skeleton-json needs one of --udp ADDR or --stdin")),
            },
            SourceKind::Camera => PersonSource::Camera {
                source: self.camera.clone().ok_or_else(|| anyhow!("--source camera needs --camera SRC"))?,
                python: self.camera_python.clone(),
            },
        };
        let folder = self.frames.as_ref().filter(|p| !is_mcap(p));
        if folder.is_none() && self.fps.is_some() {
            return Err(anyhow!("--fps belongs to --frames DIR (a recording's frames keep their times)"));
        }
        if self.frames.is_none() && self.loop_frames {
            return Err(anyhow!("--loop-frames belongs to --frames"));
        }
        let feeds = [
            self.frames.is_some(),
            self.webcam.is_some(),
            self.kinect.is_some(),
            self.ros2_cloud.is_some(),
            self.ros2_image.is_some(),
        ];
        if feeds.iter().filter(|&&f| f).count() > 1 {
            return Err(anyhow!(
                "--frames, --webcam, --kinect, --ros2-cloud and --ros2-image are each a camera: give one"
            ));
        }
        let frames = match (&self.frames, &self.webcam, self.kinect) {
            (Some(path), ..) if is_mcap(path) => {
                FramesFrom::Recording { path: path.clone(), looping: self.loop_frames }
            }
            (Some(dir), ..) => FramesFrom::Folder { dir: dir.clone(), fps: self.fps, looping: self.loop_frames },
            (None, Some(device), _) => FramesFrom::Webcam(device.clone()),
            (None, None, Some(n)) => FramesFrom::Kinect(n),
            (None, None, None) => self.ros2_frames()?,
        };
        if self.ros2_domain.is_some() && self.ros2_cloud.is_none() && self.ros2_image.is_none() {
            return Err(anyhow!("--ros2-domain belongs to --ros2-cloud or --ros2-image"));
        }
        if let (FramesFrom::Webcam(device), None) = (&frames, &self.calibration) {
            return Err(anyhow!(
                "--webcam {} needs --calibration FILE: where the table is in its image (veer calibrate)",
                device.display()
            ));
        }
        Ok(PerceiveConfig {
            obstacle_rate_hz: self.obstacle_rate_hz,
            image_rate_hz: self.image_rate_hz,
            image_encoding: self.image_encoding,
            person,
            frames,
            calibration: self.calibration.clone(),
        })
    }
}

impl PerceiveArgs {
    /// `--ros2-cloud` or `--ros2-image` (checked names, the domain), else the scenario's camera.
    fn ros2_frames(&self) -> anyhow::Result<FramesFrom> {
        let domain = || {
            let env = std::env::var("ROS_DOMAIN_ID").ok();
            ros2::names::domain("--ros2-domain", self.ros2_domain, env.as_deref()).map_err(anyhow::Error::msg)
        };
        let topic = |flag: &str, t: &str| ros2::names::topic_name(t).map_err(|e| anyhow!("{flag}: {e}"));
        Ok(match (&self.ros2_cloud, &self.ros2_image) {
            (Some(t), _) => FramesFrom::Ros2Cloud { topic: topic("--ros2-cloud", t)?, domain: domain()? },
            (None, Some(t)) => FramesFrom::Ros2Image { topic: topic("--ros2-image", t)?, domain: domain()? },
            (None, None) => FramesFrom::Scenario,
        })
    }
}

/// Whether `--frames` names a recording (a file) rather than a folder.
fn is_mcap(path: &std::path::Path) -> bool {
    path.is_file() || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}
