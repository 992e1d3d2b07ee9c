//! The webcam path of the paper (Figs. 15 and 19): a colour frame of the table → blobs per
//! colour class ([`crate::color`]) → their centroids and areas on the table plane through
//! the calibration's homography → tracks ([`crate::track`]) → obstacles in the robot frame:
//! a sphere centred `center_height_m` above the table, or a vertical capsule standing on it
//! `height_m` tall, of the radius of a disc with the blob's table area (times
//! `radius_scale`, clamped to [`min_radius_m`, `max_radius_m`]), with the track's id and
//! velocity.
//!
//! [`min_radius_m`]: TableParams::min_radius_m
//! [`max_radius_m`]: TableParams::max_radius_m

use image::RgbImage;
use protocol::{ObstacleMsg, ShapeMsg};
use serde::{Deserialize, Serialize};

use crate::calibration::Calibration;
use crate::color::{Blob, BlobDetector, BlobParams, ColorClass};
use crate::frame::{FrameError, check_size};
use crate::track::{Measurement, OutOfOrder, TrackParams, Tracker};

/// The shape reported for an object on the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TableShape {
    /// A sphere (the planar lab arm's obstacles, in its plane).
    #[default]
    Sphere,
    /// A vertical capsule standing on the table (a rod, a bottle).
    Capsule,
}

/// Tunables of the table pipeline (the `[webcam]` table of a perception configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableParams {
    /// The colour classes (default red, green, blue, yellow).
    pub classes: Vec<ColorClass>,
    /// Blob detection.
    pub blobs: BlobParams,
    /// Tracking.
    pub track: TrackParams,
    /// Reported shape. Default sphere.
    pub shape: TableShape,
    /// Capsule height above the table (m). Default 0.1.
    pub height_m: f64,
    /// Sphere centre above the table (m). Default 0.
    pub center_height_m: f64,
    /// Factor on the radius from the blob's area. Default 1.
    pub radius_scale: f64,
    /// Smallest reported radius (m). Default 0.005.
    pub min_radius_m: f64,
    /// Largest reported radius (m). Default 0.3.
    pub max_radius_m: f64,
}

impl Default for TableParams {
    fn default() -> Self {
        Self {
            classes: ColorClass::defaults(),
            blobs: BlobParams::default(),
            track: TrackParams::default(),
            shape: TableShape::Sphere,
            height_m: 0.1,
            center_height_m: 0.0,
            radius_scale: 1.0,
            min_radius_m: 0.005,
            max_radius_m: 0.3,
        }
    }
}

impl TableParams {
    /// Check every value; the message names the offending one.
    pub fn validate(&self) -> Result<(), String> {
        self.track.validate()?;
        for (name, v) in
            [("height_m", self.height_m), ("radius_scale", self.radius_scale), ("min_radius_m", self.min_radius_m)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be positive and finite"));
            }
        }
        if !(self.max_radius_m.is_finite() && self.max_radius_m >= self.min_radius_m) {
            return Err(format!(
                "max_radius_m = {} must be at least min_radius_m = {}",
                self.max_radius_m, self.min_radius_m
            ));
        }
        if !self.center_height_m.is_finite() {
            return Err(format!("center_height_m = {} must be finite", self.center_height_m));
        }
        Ok(())
    }
}

/// Why a frame was not used.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The frame does not fit the calibration.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// Frames out of order.
    #[error(transparent)]
    Order(#[from] OutOfOrder),
}

/// What one frame gave.
#[derive(Debug, Clone, Default)]
pub struct TableOutput {
    /// The obstacles (robot frame), one per reported track.
    pub obstacles: Vec<ObstacleMsg>,
    /// The blobs found (image and table coordinates).
    pub blobs: Vec<Blob>,
    /// The track id of each blob, if its track is reported.
    pub blob_ids: Vec<Option<u32>>,
    /// Blobs whose measurement was partly hidden (the track coasted).
    pub occluded: usize,
}

/// Colour frames in, obstacles out; keeps tracks between frames.
#[derive(Debug, Clone)]
pub struct TablePipeline {
    params: TableParams,
    calibration: Calibration,
    detector: BlobDetector,
    tracker: Tracker,
    meas: Vec<Measurement>,
    meas_blob: Vec<usize>,
    out: TableOutput,
}

impl TablePipeline {
    /// A pipeline of `params` on the table of `calibration`.
    pub fn new(params: TableParams, calibration: Calibration) -> Result<Self, String> {
        params.validate()?;
        let detector = BlobDetector::new(params.classes.clone(), params.blobs.clone())?;
        let tracker = Tracker::new(params.track.clone());
        Ok(Self {
            params,
            calibration,
            detector,
            tracker,
            meas: Vec::new(),
            meas_blob: Vec::new(),
            out: TableOutput::default(),
        })
    }

    /// Classify a frame's pixels on `n` threads (1 or 2, [`BlobDetector::with_threads`]).
    pub fn with_threads(mut self, n: usize) -> Self {
        self.detector = self.detector.with_threads(n);
        self
    }

    /// The classes' names, by index.
    pub fn class_name(&self, class: usize) -> &str {
        self.params.classes.get(class).map_or("?", |c| c.name.as_str())
    }

    /// Process the frame taken at `stamp_ns`.
    pub fn process(&mut self, img: &RgbImage, stamp_ns: u64) -> Result<&TableOutput, TableError> {
        if let Some([w, h]) = self.calibration.image_size_px {
            check_size("colour frame", img.dimensions(), (w, h))?;
        }
        let out = &mut self.out;
        self.detector.detect(img, Some(&self.calibration.homography), &mut out.blobs);
        self.meas.clear();
        self.meas_blob.clear();
        for (bi, b) in out.blobs.iter().enumerate() {
            if let (Some(p), Some(a)) = (b.table_m, b.table_area_m2) {
                self.meas.push(Measurement { class: b.class, position_m: p, area_m2: a, clipped: b.at_border });
                self.meas_blob.push(bi);
            }
        }
        self.tracker.update(stamp_ns, &self.meas)?;
        let p = &self.params;
        let z0 = self.calibration.table_z_m;
        out.obstacles.clear();
        out.blob_ids.clear();
        out.blob_ids.resize(out.blobs.len(), None);
        out.occluded = 0;
        for t in self.tracker.reported() {
            if let Some(&bi) = t.measurement.and_then(|mi| self.meas_blob.get(mi)) {
                out.blob_ids[bi] = Some(t.id);
            }
            out.occluded += usize::from(t.occluded && t.measurement.is_some());
            let r = ((t.area_m2 / std::f64::consts::PI).sqrt() * p.radius_scale).clamp(p.min_radius_m, p.max_radius_m);
            let (shape, z) = match p.shape {
                TableShape::Sphere => (ShapeMsg::Sphere { radius_m: r }, z0 + p.center_height_m),
                TableShape::Capsule => (
                    ShapeMsg::Capsule { half_length_m: (p.height_m / 2.0 - r).max(0.0), radius_m: r },
                    z0 + p.height_m / 2.0,
                ),
            };
            out.obstacles.push(ObstacleMsg {
                id: t.id,
                shape,
                position_m: [t.position_m.x, t.position_m.y, z],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                velocity_m_s: [t.velocity_m_s.x, t.velocity_m_s.y, 0.0],
            });
        }
        Ok(&self.out)
    }
}
