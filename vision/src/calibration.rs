//! The table calibration of `veer calibrate`: four or more image points paired with their
//! positions on the table in the robot frame (clicked pixel coordinates, or markers of a
//! colour class detected in a calibration image), fitted to the image → table
//! [`Homography`] and saved as TOML with its reprojection error. The table is the plane
//! `z = table_z_m` of the robot frame, so the obstacles the pipeline reports are in the
//! robot's frame.

use std::path::Path;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::color::{BlobDetector, BlobParams, ColorClass};
use crate::homography::{Homography, HomographyError};

/// One correspondence: where a table point is in the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationPoint {
    /// Its pixel (u right, v down; a clicked coordinate) — or `marker`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pixel_px: Option<[f64; 2]>,
    /// The colour class whose largest blob in the calibration image marks the point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker: Option<String>,
    /// Its position on the table (m, robot frame x, y).
    pub table_m: [f64; 2],
}

/// A calibration file before fitting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationInput {
    /// Height of the table plane in the robot frame (m). Default 0.
    #[serde(default)]
    pub table_z_m: f64,
    /// The image size the pixels refer to (checked against every frame), if known.
    #[serde(default)]
    pub image_size_px: Option<[u32; 2]>,
    /// The correspondences (four or more).
    pub points: Vec<CalibrationPoint>,
    /// Colour classes of the markers (default: [`ColorClass::defaults`]).
    #[serde(default)]
    pub classes: Vec<ColorClass>,
}

/// A fitted calibration, as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Image → table (robot frame x, y) homography.
    pub homography: Homography,
    /// Height of the table plane (m, robot frame).
    pub table_z_m: f64,
    /// The image size (px), if known.
    #[serde(default)]
    pub image_size_px: Option<[u32; 2]>,
    /// Root-mean-square distance between each pixel and its table point mapped back (px).
    pub reprojection_rms_px: f64,
    /// The largest such distance (px).
    pub reprojection_max_px: f64,
    /// Root-mean-square distance between each table point and its pixel mapped (m).
    pub table_rms_m: f64,
    /// Correspondences used.
    pub points: usize,
}

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Reading or writing the file.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML for a calibration.
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A point is neither clicked nor a marker, or both.
    #[error("point {index}: give exactly one of pixel_px and marker")]
    PointKind {
        /// Index.
        index: usize,
    },
    /// Markers need a calibration image.
    #[error("point {index} is marker {marker:?}: pass the calibration image (--image)")]
    NoImage {
        /// Index.
        index: usize,
        /// Class name.
        marker: String,
    },
    /// A marker's class is not among the classes.
    #[error("point {index}: marker class {marker:?} is not one of {known:?}")]
    UnknownClass {
        /// Index.
        index: usize,
        /// Class name.
        marker: String,
        /// The classes.
        known: Vec<String>,
    },
    /// A marker's class has no blob in the image.
    #[error("point {index}: no {marker:?} blob in the calibration image")]
    MarkerNotFound {
        /// Index.
        index: usize,
        /// Class name.
        marker: String,
    },
    /// Two points use the same marker class.
    #[error("points {first} and {second} both use marker {marker:?}: one class per marker")]
    MarkerTwice {
        /// First index.
        first: usize,
        /// Second.
        second: usize,
        /// Class name.
        marker: String,
    },
    /// The classes are invalid.
    #[error("classes: {0}")]
    Classes(String),
    /// The fit failed.
    #[error(transparent)]
    Fit(#[from] HomographyError),
    /// A table height that is not finite.
    #[error("table_z_m = {0} must be finite")]
    TableZ(f64),
    /// A saved calibration that cannot be one: a non-finite number, a singular homography.
    #[error("{path}: {field} = {value} is invalid: {expected}")]
    Invalid {
        /// File.
        path: String,
        /// Which field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is valid.
        expected: &'static str,
    },
}

fn read(path: &Path) -> Result<String, CalibrationError> {
    std::fs::read_to_string(path).map_err(|source| CalibrationError::Io { path: path.display().to_string(), source })
}

impl CalibrationInput {
    /// Load from a TOML file.
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        Self::from_toml_str(&read(path)?, &path.display().to_string())
    }

    /// Parse the TOML text `text` (`name` names it in errors).
    pub fn from_toml_str(text: &str, name: &str) -> Result<Self, CalibrationError> {
        toml::from_str(text).map_err(|e| CalibrationError::Parse { path: name.to_string(), message: e.to_string() })
    }

    /// The pixel of every point (markers found in `image`).
    pub fn pixels(&self, image: Option<&RgbImage>) -> Result<Vec<[f64; 2]>, CalibrationError> {
        let classes = if self.classes.is_empty() { ColorClass::defaults() } else { self.classes.clone() };
        let mut blobs = Vec::new();
        let mut detected = false;
        let mut detector = BlobDetector::new(classes.clone(), BlobParams { min_area_px: 10, ..BlobParams::default() })
            .map_err(CalibrationError::Classes)?;
        let mut used: Vec<(String, usize)> = Vec::new();
        let mut out = Vec::with_capacity(self.points.len());
        for (index, p) in self.points.iter().enumerate() {
            match (&p.pixel_px, &p.marker) {
                (Some(px), None) => out.push(*px),
                (None, Some(marker)) => {
                    if let Some((_, first)) = used.iter().find(|(m, _)| m == marker) {
                        return Err(CalibrationError::MarkerTwice {
                            first: *first,
                            second: index,
                            marker: marker.clone(),
                        });
                    }
                    used.push((marker.clone(), index));
                    let Some(img) = image else {
                        return Err(CalibrationError::NoImage { index, marker: marker.clone() });
                    };
                    let Some(c) = classes.iter().position(|c| &c.name == marker) else {
                        return Err(CalibrationError::UnknownClass {
                            index,
                            marker: marker.clone(),
                            known: classes.iter().map(|c| c.name.clone()).collect(),
                        });
                    };
                    if !detected {
                        detector.detect(img, None, &mut blobs);
                        detected = true;
                    }
                    let Some(b) = blobs.iter().find(|b| b.class == c) else {
                        return Err(CalibrationError::MarkerNotFound { index, marker: marker.clone() });
                    };
                    out.push(b.centroid_px);
                }
                _ => return Err(CalibrationError::PointKind { index }),
            }
        }
        Ok(out)
    }

    /// Fit the calibration (`image` for the markers).
    pub fn solve(&self, image: Option<&RgbImage>) -> Result<Calibration, CalibrationError> {
        if !self.table_z_m.is_finite() {
            return Err(CalibrationError::TableZ(self.table_z_m));
        }
        let pixels = self.pixels(image)?;
        let table: Vec<[f64; 2]> = self.points.iter().map(|p| p.table_m).collect();
        let h = Homography::fit(&pixels, &table)?;
        let (mut sum_px, mut max_px, mut sum_m) = (0.0f64, 0.0f64, 0.0f64);
        for (px, t) in pixels.iter().zip(&table) {
            let back = h.unmap(*t).unwrap_or([f64::INFINITY; 2]);
            let e = ((back[0] - px[0]).powi(2) + (back[1] - px[1]).powi(2)).sqrt();
            sum_px += e * e;
            max_px = max_px.max(e);
            let fwd = h.map(*px).unwrap_or([f64::INFINITY; 2]);
            sum_m += (fwd[0] - t[0]).powi(2) + (fwd[1] - t[1]).powi(2);
        }
        let n = pixels.len() as f64;
        Ok(Calibration {
            homography: h,
            table_z_m: self.table_z_m,
            image_size_px: self.image_size_px.or(image.map(|i| [i.width(), i.height()])),
            reprojection_rms_px: (sum_px / n).sqrt(),
            reprojection_max_px: max_px,
            table_rms_m: (sum_m / n).sqrt(),
            points: pixels.len(),
        })
    }
}

impl Calibration {
    /// Load a fitted calibration.
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        Self::from_toml_str(&read(path)?, &path.display().to_string())
    }

    /// Parse and check the TOML text of a fitted calibration (`name` names it in errors):
    /// every number finite (TOML allows `nan` and `inf`), the homography invertible, the
    /// image size not empty.
    pub fn from_toml_str(text: &str, name: &str) -> Result<Self, CalibrationError> {
        let c: Self = toml::from_str(text)
            .map_err(|e| CalibrationError::Parse { path: name.to_string(), message: e.to_string() })?;
        let invalid = |field, value: String, expected| CalibrationError::Invalid {
            path: name.to_string(),
            field,
            value,
            expected,
        };
        let m: [[f64; 3]; 3] = c.homography.into();
        if m.iter().flatten().any(|x| !x.is_finite()) {
            return Err(invalid("homography", format!("{m:?}"), "nine finite numbers"));
        }
        if !c.homography.is_invertible() {
            return Err(invalid("homography", format!("{m:?}"), "an invertible matrix (a singular one maps nothing)"));
        }
        for (field, v) in [
            ("table_z_m", c.table_z_m),
            ("reprojection_rms_px", c.reprojection_rms_px),
            ("reprojection_max_px", c.reprojection_max_px),
            ("table_rms_m", c.table_rms_m),
        ] {
            if !v.is_finite() {
                return Err(invalid(field, v.to_string(), "a finite number"));
            }
        }
        if let Some([w, h]) = c.image_size_px
            && (w == 0 || h == 0)
        {
            return Err(invalid("image_size_px", format!("[{w}, {h}]"), "a width and a height above 0"));
        }
        Ok(c)
    }

    /// As TOML, with a header saying what the numbers are.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# veer table calibration: image pixel (u, v) → table (x, y) in the robot frame, on z = table_z_m.\n\
             # Reprojection error {:.3} px rms, {:.3} px max ({:.2} mm rms on the table), {} points.\n{body}",
            self.reprojection_rms_px,
            self.reprojection_max_px,
            self.table_rms_m * 1e3,
            self.points
        )
    }

    /// The calibration of a known camera looking at the table plane (exact: four table
    /// points projected). For simulated cameras and tests.
    pub fn of_camera(
        camera: &crate::camera::Camera,
        table_z_m: f64,
        corners_m: [[f64; 2]; 4],
    ) -> Result<Self, CalibrationError> {
        let mut points = Vec::new();
        for c in corners_m {
            let Some(px) = camera.project(&nalgebra::Vector3::new(c[0], c[1], table_z_m)) else {
                return Err(CalibrationError::Fit(HomographyError::Degenerate(4)));
            };
            points.push(CalibrationPoint { pixel_px: Some(px), marker: None, table_m: c });
        }
        let k = camera.intrinsics;
        CalibrationInput { table_z_m, image_size_px: Some([k.width_px, k.height_px]), points, classes: Vec::new() }
            .solve(None)
    }
}
