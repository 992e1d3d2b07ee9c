//! The perception service's parameters: what it runs with ([`PerceiveConfig`]: the person's
//! source, the obstacle camera's frames, the rates; from `veer perceive`'s flags or `veer
//! up`'s defaults) and what can be changed while it runs ([`PerceiveParams`],
//! `veer/<cell>/params/perceive`).

use std::net::SocketAddr;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// What can be changed while perception runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceiveParams {
    /// Obstacle publication rate in real time (Hz), from 0.1 to 10 000. Default 30.
    pub obstacle_rate_hz: f64,
}

impl PerceiveParams {
    /// The defaults.
    pub const DEFAULT: Self = Self { obstacle_rate_hz: 30.0 };
}

impl Default for PerceiveParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl PerceiveParams {
    /// Check the ranges (the message names the parameter and the value).
    pub fn validate(&self) -> Result<(), String> {
        let r = self.obstacle_rate_hz;
        if r.is_finite() && (0.1..=10_000.0).contains(&r) {
            Ok(())
        } else {
            Err(format!("obstacle_rate_hz = {r} is invalid: finite, from 0.1 to 10000 Hz"))
        }
    }
}

/// Where the person's skeletons come from.
#[derive(Debug, Clone, PartialEq)]
pub enum PersonSource {
    /// The scenario's `[human]` capture, if it has one.
    Scenario,
    /// A BVH motion capture, placed and played as the scenario's `[human]` says but for
    /// what is given here.
    Bvh {
        /// The file.
        path: PathBuf,
        /// Capture seconds per cell second (`None`: the scenario's, else 1).
        speed: Option<f64>,
        /// Capture time at cell time 0 (s; `None`: the scenario's).
        start_s: Option<f64>,
        /// Play it once (by default it loops as the scenario's does).
        once: bool,
    },
    /// JSON lines of an external body tracker (`human::json`) in UDP datagrams to this
    /// address.
    Udp(SocketAddr),
    /// The same lines on standard input.
    Stdin,
    /// RGB pose estimation (MediaPipe BlazePose) by the camera sidecar
    /// (`tools/camera/pose_sidecar.py`, compiled in).
    Camera {
        /// What it reads: a webcam index (`0`) or `/dev/videoN`, a video, an image, a folder.
        source: String,
        /// The Python with MediaPipe that runs it (`None`: `$VEER_CAMERA_PYTHON`, else
        /// `python3`).
        python: Option<PathBuf>,
    },
}

impl PersonSource {
    /// Its name, as `--source` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Scenario => "scenario",
            Self::Bvh { .. } => "bvh",
            Self::Udp(_) | Self::Stdin => "skeleton-json",
            Self::Camera { .. } => "camera",
        }
    }
}

/// Where the obstacle camera's frames come from (the scenario's `[camera]` sets the
/// pipeline).
#[derive(Debug, Clone, PartialEq)]
pub enum FramesFrom {
    /// Rendered from the scenario (when it has a `[camera]`).
    Scenario,
    /// Files of a folder in name order (PNG/JPEG colour, 16-bit PNG depth), one every 1/fps
    /// of cell time.
    Folder {
        /// The folder.
        dir: PathBuf,
        /// Frames per second (`None`: the camera's `rate_hz`).
        fps: Option<f64>,
        /// Start over after the last (by default the camera stops there).
        looping: bool,
    },
    /// The frames of an MCAP recording, each at its recorded time.
    Recording {
        /// The file.
        path: PathBuf,
        /// Start over after the last.
        looping: bool,
    },
    /// A V4L2 MJPEG webcam watching the table (with a calibration).
    Webcam(PathBuf),
    /// Kinect v1 number N (libfreenect's count), placed as the scenario's depth `[camera]`.
    Kinect(u32),
    /// A ROS 2 `sensor_msgs/msg/PointCloud2` topic (rmw_zenoh), into the depth pipeline.
    Ros2Cloud {
        /// The topic (fully qualified).
        topic: String,
        /// The ROS domain.
        domain: u32,
    },
    /// A ROS 2 `sensor_msgs/msg/Image` topic (rgb8, bgr8) and its `/compressed`
    /// `sensor_msgs/msg/CompressedImage` (JPEG, PNG), into the table pipeline.
    Ros2Image {
        /// The topic (fully qualified).
        topic: String,
        /// The ROS domain.
        domain: u32,
    },
}

/// How perception sends the camera's frames (`--image-encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ImageCoding {
    /// JPEG colour (q85, ~24 kB a 640 × 480 frame), 16-bit PNG depth: for links to other
    /// hosts and small recordings; encoding costs perception a few ms a frame.
    Compressed,
    /// RGB8 colour (0.9 MB a frame, its pixels moved into the message: no encoding, no
    /// copy) and 16-bit depth: for a viewer and a recorder on this host, which map it from
    /// Zenoh's shared memory; across hosts 4.6 MB/s at 5 Hz, and recordings grow as much.
    Raw,
}

/// What the perception service runs with besides its scenario, each default written once
/// here ([`PerceiveConfig::DEFAULT`]); `veer perceive`'s flags map onto it
/// ([`crate::PerceiveArgs::config`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PerceiveConfig {
    /// Obstacle (and skeleton) publication rate in real time (Hz); targets follow every
    /// state. Default [`PerceiveParams::DEFAULT`]'s, 30 Hz.
    pub obstacle_rate_hz: f64,
    /// The obstacle camera's frames published (for the viewer and recordings) at most this
    /// often (Hz of cell time; 0: never). Default 5.
    pub image_rate_hz: f64,
    /// How those frames are sent. Default compressed.
    pub image_encoding: ImageCoding,
    /// Where the person comes from. Default the scenario.
    pub person: PersonSource,
    /// Where the obstacle camera's frames come from. Default the scenario.
    pub frames: FramesFrom,
    /// A real webcam's table calibration (`veer calibrate`) for the scenario's table
    /// camera. Default `None`: the scenario's camera, calibrated exactly.
    pub calibration: Option<PathBuf>,
}

impl PerceiveConfig {
    /// The defaults.
    pub const DEFAULT: Self = Self {
        obstacle_rate_hz: PerceiveParams::DEFAULT.obstacle_rate_hz,
        image_rate_hz: 5.0,
        image_encoding: ImageCoding::Compressed,
        person: PersonSource::Scenario,
        frames: FramesFrom::Scenario,
        calibration: None,
    };
}

impl Default for PerceiveConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}
