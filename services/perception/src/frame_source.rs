//! Where a camera's frames come from, behind one trait: rendered from the scene
//! ([`crate::render::Renderer`], a scenario's `[camera]`), the files of a folder
//! ([`crate::frames::FolderFrames`]), the frames of a recording
//! ([`crate::frames::RecordedFrames`]) or a live device ([`crate::live::LiveFrames`]). The
//! camera ([`crate::CameraCell`]) asks its source at every observation and runs what comes
//! through its pipeline; it keeps the schedule (which frame is due when), the counts and
//! the obstacles.

use image::RgbImage;
use protocol::ObstacleMsg;
use vision::{Capsule, DepthFrame};

/// A frame from a camera.
#[derive(Debug, Clone)]
pub enum Frame {
    /// A colour frame (the table camera).
    Color(RgbImage),
    /// A depth frame.
    Depth(DepthFrame),
}

/// The kind of frame a camera wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// Colour (PNG or JPEG).
    Color,
    /// Depth (16-bit grey PNG, mm).
    Depth,
}

/// What the camera knows at an observation, for its source.
#[derive(Debug, Clone, Copy)]
pub struct Sight<'a> {
    /// Cell time (s).
    pub t_s: f64,
    /// Whether a frame is due now by the camera's rate (sources with their own times, a
    /// recording's or a device's, ignore it).
    pub due: bool,
    /// The index of the frame due (the renderer's noise seed follows it).
    pub index: u64,
    /// The kind of frame the camera's pipeline takes.
    pub kind: FrameKind,
    /// The scripted obstacles now (what a rendering camera sees).
    pub truth: &'a [ObstacleMsg],
    /// The robot's capsules now (what occludes a rendered scene).
    pub robot: &'a [Capsule],
}

/// What a source has at an observation.
#[derive(Debug, Default)]
pub struct Polled {
    /// The newest frame, with its stamp (ns of cell time); older ones it overtook are
    /// skipped.
    pub frame: Option<(Frame, u64)>,
    /// Frames lost since the last poll, with their reasons.
    pub lost: Vec<String>,
    /// Why no frame will come any more, when that happened (once).
    pub ended: Option<String>,
}

/// A source of camera frames.
pub trait FrameSource: std::fmt::Debug + Send {
    /// What the source has at `sight`.
    fn poll(&mut self, sight: &Sight<'_>) -> Polled;

    /// The frame rate the source sets (a folder's `--fps`), if it sets one; else the
    /// camera's own rate schedules the frames.
    fn fps(&self) -> Option<f64> {
        None
    }
}
