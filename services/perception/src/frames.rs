//! Recorded frames played as a camera (`veer perceive --frames DIR|FILE.mcap`):
//!
//! - [`FolderFrames`]: image files in name order (`frame-0000.png`, `frame-0001.jpg`, …),
//!   PNG or JPEG colour frames for a table camera, 16-bit grey PNG depth frames (mm) for a
//!   depth camera, one every 1/fps of cell time from t = 0;
//! - [`RecordedFrames`]: the camera frames of an MCAP recording (`veer record`'s, written in
//!   the Foxglove schemas; or any recording with `foxglove.CompressedImage` /
//!   `foxglove.RawImage` frames of one topic), each at its own stamp less the first's.
//!
//! A frame that cannot be read or decoded is dropped and counted by the camera
//! ([`crate::CameraCell`]); after the last frame the camera sends nothing more (unless it
//! loops), so the obstacles age and the controllers' stale-perception rule stops the task —
//! as when a device vanishes ([`crate::live`]).

use std::path::{Path, PathBuf};

use image::RgbImage;
use protocol::{CameraImage, ImageEncoding, foxglove};
use vision::DepthFrame;

use crate::ahead::Ahead;
pub use crate::frame_source::{Frame, FrameKind};
use crate::frame_source::{FrameSource, Polled, Sight};
use protocol::ns_of_s;

/// A folder of frames.
#[derive(Debug, Clone)]
pub struct FolderFrames {
    dir: PathBuf,
    files: Vec<PathBuf>,
    fps: f64,
    looping: bool,
    /// The next frame, decoded while its time comes.
    ahead: Ahead,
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
        Ok(Self { dir: dir.to_path_buf(), files, fps, looping, ahead: Ahead::default() })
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
        self.job(index, kind)()
    }

    /// Reading and decoding frame `index` as `kind`, to be done anywhere.
    fn job(&self, index: usize, kind: FrameKind) -> crate::ahead::Job {
        let path = self.files[index % self.files.len()].clone();
        let name = path.strip_prefix(&self.dir).unwrap_or(&path).display().to_string();
        Box::new(move || {
            let bytes = std::fs::read(&path).map_err(|e| format!("{name}: {e}"))?;
            match kind {
                FrameKind::Color => vision::frame::decode_color(&name, &bytes).map(Frame::Color),
                FrameKind::Depth => vision::frame::decode_depth(&name, &bytes).map(Frame::Depth),
            }
            .map_err(|e| e.to_string())
        })
    }
}

/// The file of the frame due, read and decoded; after the last (not looping) the end.
impl FrameSource for FolderFrames {
    fn poll(&mut self, s: &Sight<'_>) -> Polled {
        let mut out = Polled::default();
        if !s.due {
            return out;
        }
        match self.index_at(s.t_s) {
            Some(i) => {
                let frame = self.ahead.take(i).unwrap_or_else(|| self.read(i, s.kind));
                // The next frame is decoded while the cell waits for it.
                let next = if self.looping { (i + 1) % self.len() } else { i + 1 };
                if next < self.len() {
                    let job = self.job(next, s.kind);
                    self.ahead.start(next, job);
                }
                match frame {
                    Ok(frame) => out.frame = Some((frame, ns_of_s(s.t_s))),
                    Err(e) => out.lost.push(e),
                }
            }
            None => out.ended = Some(format!("the last of the folder's {} frames was shown", self.len())),
        }
        out
    }

    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }
}

/// A frame of `kind` from an image message (`what` names it in errors).
pub fn of_image(what: &str, img: &CameraImage, kind: FrameKind) -> Result<Frame, String> {
    let size = (img.width_px, img.height_px);
    match (img.encoding, kind) {
        (ImageEncoding::Jpeg | ImageEncoding::Png, FrameKind::Color) => {
            vision::frame::decode_color(what, &img.data).map(Frame::Color).map_err(|e| e.to_string())
        }
        (ImageEncoding::Png, FrameKind::Depth) => {
            vision::frame::decode_depth(what, &img.data).map(Frame::Depth).map_err(|e| e.to_string())
        }
        (ImageEncoding::Rgb8, FrameKind::Color) => rgb8(what, size, img.data.clone()),
        (ImageEncoding::Mono16, FrameKind::Depth) => {
            DepthFrame::from_le_bytes(size.0, size.1, &img.data).map(Frame::Depth).map_err(|e| format!("{what}: {e}"))
        }
        (e, k) => {
            Err(format!("{what}: a {e:?} image is no {} frame", if k == FrameKind::Color { "colour" } else { "depth" }))
        }
    }
}

/// [`of_image`] of an image given away: raw RGB8 pixels are moved into the frame, not
/// copied.
pub fn of_owned_image(what: &str, img: CameraImage, kind: FrameKind) -> Result<Frame, String> {
    match (img.encoding, kind) {
        (ImageEncoding::Rgb8, FrameKind::Color) => rgb8(what, (img.width_px, img.height_px), img.data),
        _ => of_image(what, &img, kind),
    }
}

fn rgb8(what: &str, (w, h): (u32, u32), data: Vec<u8>) -> Result<Frame, String> {
    let len = data.len();
    RgbImage::from_raw(w, h, data)
        .map(Frame::Color)
        .ok_or_else(|| format!("{what}: {len} bytes for a {w} × {h} rgb8 image"))
}

/// The camera frames of an MCAP recording, in stamp order.
#[derive(Debug, Clone)]
pub struct RecordedFrames {
    topic: String,
    /// Cell time of each frame from the first (s), and the frame.
    frames: Vec<(f64, CameraImage)>,
    next: usize,
    looping: bool,
    lap: u64,
    /// The next frame, decoded while its time comes (keyed by lap and index).
    ahead: Ahead,
}

impl RecordedFrames {
    /// The frames of `path`: every message in a Foxglove image schema (or veer's
    /// `CameraImage`) of one topic; other channels are ignored. Errors name the file and, for
    /// a bad frame, its index and topic.
    pub fn open(path: &Path, looping: bool) -> Result<Self, String> {
        let name = path.display();
        // The project's one MCAP reader: a recording cut short gives its complete chunks.
        let (found, end) = recording::camera_frames(path).map_err(|e| format!("--frames {e}"))?;
        if let recording::End::CutShort { reason } = end {
            tracing::warn!(file = %name, frames = found.len(), "the recording is cut short ({reason}): playing the frames of its complete chunks");
        }
        let mut frames = Vec::with_capacity(found.len());
        let mut topics = std::collections::BTreeSet::new();
        for (channel, img) in found {
            topics.insert(channel.topic.clone());
            frames.push(img);
        }
        if topics.len() > 1 {
            let list: Vec<&str> = topics.iter().map(String::as_str).collect();
            return Err(format!(
                "--frames {name}: camera frames on {} topics ({}); veer plays one camera",
                list.len(),
                list.join(", ")
            ));
        }
        let Some(topic) = topics.pop_first() else {
            return Err(format!(
                "--frames {name}: no camera frames ({} or {} on any channel)",
                foxglove::COMPRESSED_IMAGE,
                foxglove::RAW_IMAGE
            ));
        };
        frames.sort_by_key(|f| f.stamp_ns);
        let t0 = frames[0].stamp_ns;
        let frames = frames.into_iter().map(|f| ((f.stamp_ns - t0) as f64 * 1e-9, f)).collect();
        Ok(Self { topic, frames, next: 0, looping, lap: 0, ahead: Ahead::default() })
    }

    /// Frames in the recording.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there is none (never: `open` refuses it).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The topic they were recorded on.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// One lap (s): the span plus one mean gap.
    fn period_s(&self) -> f64 {
        let span = self.frames.last().map_or(0.0, |f| f.0);
        span + if self.frames.len() > 1 { span / (self.frames.len() - 1) as f64 } else { 1.0 }
    }

    /// The newest frame due by `t_s` that was not taken yet (frames overtaken by a later one
    /// are skipped), with its time.
    pub fn take(&mut self, t_s: f64) -> Due {
        if self.next >= self.frames.len() {
            if !self.looping {
                return Due::Ended;
            }
            self.next = 0;
            self.lap += 1;
        }
        let offset = self.lap as f64 * self.period_s();
        let mut due = None;
        while self.next < self.frames.len() && self.frames[self.next].0 + offset <= t_s + 1e-9 {
            due = Some(self.next);
            self.next += 1;
        }
        match due {
            Some(i) => Due::Frame(self.frames[i].0 + offset, i),
            None => Due::Nothing,
        }
    }

    /// Decoding frame `index` of lap `lap`: its pixels given away when the recording is
    /// played once (each frame is shown once), copied when it loops.
    fn job(&mut self, index: usize, lap: u64, kind: FrameKind) -> crate::ahead::Job {
        let at_s = self.frames[index].0 + lap as f64 * self.period_s();
        let img = &mut self.frames[index].1;
        let img = if self.looping {
            img.clone()
        } else {
            let empty = CameraImage::new(img.stamp_ns, "", img.encoding, [0, 0], Vec::new());
            std::mem::replace(img, empty)
        };
        Box::new(move || of_owned_image(&format!("frame of {at_s:.3} s"), img, kind))
    }
}

/// The newest frame due by the observation, decoded, at its recorded time; after the last
/// (not looping) the end.
impl FrameSource for RecordedFrames {
    fn poll(&mut self, s: &Sight<'_>) -> Polled {
        let mut out = Polled::default();
        let frames = self.len();
        let (at_s, i) = match self.take(s.t_s) {
            Due::Frame(at_s, i) => (at_s, i),
            Due::Nothing => return out,
            Due::Ended => {
                out.ended = Some(format!("the last of the recording's {frames} frames was shown"));
                return out;
            }
        };
        let frame = match self.ahead.take(key(self.lap, frames, i)) {
            Some(frame) => frame,
            None => self.job(i, self.lap, s.kind)(),
        };
        // The next frame (after the last, the first of the next lap) is decoded while the
        // cell waits for it.
        let next =
            if self.next < frames { Some((self.next, self.lap)) } else { self.looping.then_some((0, self.lap + 1)) };
        if let Some((n, lap)) = next {
            let job = self.job(n, lap, s.kind);
            self.ahead.start(key(lap, frames, n), job);
        }
        match frame {
            Ok(frame) => out.frame = Some((frame, ns_of_s(at_s))),
            Err(e) => out.lost.push(e),
        }
        out
    }
}

/// The key of frame `index` of lap `lap` of a recording of `frames`.
fn key(lap: u64, frames: usize, index: usize) -> usize {
    (lap as usize).wrapping_mul(frames).wrapping_add(index)
}

/// What a recording has for a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Due {
    /// A frame, at its time (s), and its index.
    Frame(f64, usize),
    /// Nothing new yet.
    Nothing,
    /// No frame any more.
    Ended,
}
