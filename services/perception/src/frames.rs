//! Recorded frames: a folder of image files played as a camera (`veer perceive --frames
//! DIR`). The files are taken in name order (`frame-0000.png`, `frame-0001.jpg`, …), PNG
//! or JPEG colour frames for a table camera, 16-bit grey PNG depth frames (mm) for a depth
//! camera, one every 1/fps of cell time from t = 0. A file that cannot be read or decoded
//! is dropped and counted by the camera ([`crate::CameraCell`]); after the last file the
//! camera sends nothing more (unless it loops), so the obstacles age and the controllers'
//! stale-perception rule stops the task — as when a device vanishes.

use std::path::{Path, PathBuf};

use image::RgbImage;
use vision::DepthFrame;

/// A frame from a camera.
#[derive(Debug, Clone)]
pub enum Frame {
    /// A colour frame (the table camera).
    Color(RgbImage),
    /// A depth frame.
    Depth(DepthFrame),
}

/// A folder of frames.
#[derive(Debug, Clone)]
pub struct FolderFrames {
    dir: PathBuf,
    files: Vec<PathBuf>,
    fps: f64,
    looping: bool,
}

/// The kind of frame a camera wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// Colour (PNG or JPEG).
    Color,
    /// Depth (16-bit grey PNG, mm).
    Depth,
}

impl FolderFrames {
    /// The frames of `dir` at `fps` frames per second of cell time.
    pub fn open(dir: &Path, fps: f64, looping: bool) -> Result<Self, String> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(format!("--fps {fps} must be positive"));
        }
        let entries = std::fs::read_dir(dir).map_err(|e| format!("--frames {}: {e}", dir.display()))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(format!("--frames {}: no .png, .jpg or .jpeg files", dir.display()));
        }
        Ok(Self { dir: dir.to_path_buf(), files, fps, looping })
    }

    /// Frames in the folder.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the folder has no frame (never: `open` refuses it).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The index of the frame shown at `t_s`, `None` after the last (not looping).
    pub fn index_at(&self, t_s: f64) -> Option<usize> {
        let k = (t_s.max(0.0) * self.fps + 1e-9).floor() as usize;
        if self.looping { Some(k % self.files.len()) } else { (k < self.files.len()).then_some(k) }
    }

    /// Read and decode frame `index` as `kind`; the error names the file.
    pub fn read(&self, index: usize, kind: FrameKind) -> Result<Frame, String> {
        let path = &self.files[index % self.files.len()];
        let name = path.strip_prefix(&self.dir).unwrap_or(path).display().to_string();
        let bytes = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
        match kind {
            FrameKind::Color => vision::frame::decode_color(&name, &bytes).map(Frame::Color).map_err(|e| e.to_string()),
            FrameKind::Depth => vision::frame::decode_depth(&name, &bytes).map(Frame::Depth).map_err(|e| e.to_string()),
        }
    }
}
