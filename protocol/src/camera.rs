//! What a camera of perception shows: its frames (decimated, for viewers and recordings) and
//! what the pipeline found in them (blobs on the table, the depth point cloud by cluster).

use serde::{Deserialize, Serialize};

use crate::messages::message;
use crate::{Message, SCHEMA_VERSION, ValidationError};

/// Longest camera name (bytes).
pub const MAX_CAMERA_NAME: usize = 64;
/// Largest image payload (bytes): a raw 16-bit 1280 × 1024 frame fits.
pub const MAX_IMAGE_BYTES: usize = 4 << 20;
/// Most cloud points in one message.
pub const MAX_CLOUD_POINTS: usize = 65_536;
/// Most blobs in one message.
pub const MAX_BLOBS: usize = 256;

/// How an image's bytes are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImageEncoding {
    /// A JPEG file.
    Jpeg,
    /// A PNG file (colour, or 16-bit grey depth in millimetres).
    Png,
    /// Raw RGB, 8 bits a channel, row-major.
    Rgb8,
    /// Raw 16-bit depth in millimetres (little endian), row-major; 0 = no reading.
    Mono16,
}

/// `perception/camera/image`: a frame the pipeline used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraImage {
    /// Schema version.
    pub version: u16,
    /// When the frame was taken (ns).
    pub stamp_ns: u64,
    /// The camera's name.
    pub camera: String,
    /// Encoding of `data`.
    pub encoding: ImageEncoding,
    /// Width (px).
    pub width_px: u32,
    /// Height (px).
    pub height_px: u32,
    /// The image. Written as one byte string (`serialize_bytes`): the same bytes on the
    /// wire as a sequence of `u8` (postcard: the length, then the bytes), copied in one go
    /// instead of byte by byte (a raw 640 × 480 frame is 0.9 MB).
    #[serde(with = "crate::bytes")]
    pub data: Vec<u8>,
}

impl CameraImage {
    /// An image at `stamp_ns`.
    pub fn new(stamp_ns: u64, camera: &str, encoding: ImageEncoding, size_px: [u32; 2], data: Vec<u8>) -> Self {
        Self {
            version: SCHEMA_VERSION,
            stamp_ns,
            camera: camera.into(),
            encoding,
            width_px: size_px[0],
            height_px: size_px[1],
            data,
        }
    }

    fn check(&self) -> Result<(), ValidationError> {
        name(&self.camera)?;
        if self.width_px == 0 || self.height_px == 0 {
            return Err(ValidationError::new(
                "width_px",
                format!("{} × {} px is empty", self.width_px, self.height_px),
            ));
        }
        if self.data.len() > MAX_IMAGE_BYTES {
            return Err(ValidationError::new("data", format!("{} bytes, at most {MAX_IMAGE_BYTES}", self.data.len())));
        }
        // In u64 with checked products: a header of 2³² − 1 × 2³² − 1 px from outside must be
        // refused, not overflow (a regression case of `tests/fuzz.rs`).
        let px = u64::from(self.width_px) * u64::from(self.height_px);
        let raw = match self.encoding {
            ImageEncoding::Rgb8 => Some(px.checked_mul(3)),
            ImageEncoding::Mono16 => Some(px.checked_mul(2)),
            ImageEncoding::Jpeg | ImageEncoding::Png => None,
        };
        let raw = match raw {
            Some(None) => {
                return Err(ValidationError::new(
                    "width_px",
                    format!("{} × {} px is more than any frame", self.width_px, self.height_px),
                ));
            }
            Some(Some(n)) => Some(n),
            None => None,
        };
        if let Some(n) = raw
            && self.data.len() as u64 != n
        {
            return Err(ValidationError::new(
                "data",
                format!(
                    "{} bytes for a {} × {} {:?} image, expected {n}",
                    self.data.len(),
                    self.width_px,
                    self.height_px,
                    self.encoding
                ),
            ));
        }
        Ok(())
    }
}

fn name(camera: &str) -> Result<(), ValidationError> {
    if camera.len() > MAX_CAMERA_NAME {
        return Err(ValidationError::new("camera", format!("{} bytes, at most {MAX_CAMERA_NAME}", camera.len())));
    }
    Ok(())
}

/// A blob found in a colour frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlobMsg {
    /// Its colour class.
    pub class: String,
    /// The obstacle id it is reported as, once its track is.
    pub id: Option<u32>,
    /// Centroid (px).
    pub centroid_px: [f64; 2],
    /// Bounds: min u, min v, max u, max v (px).
    pub bounds_px: [u32; 4],
    /// Area (px).
    pub area_px: u32,
}

/// What a cloud point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PointLabel {
    /// The robot (removed by the self-filter).
    Robot,
    /// Kept, in no obstacle.
    Noise,
    /// Of the obstacle with this id.
    Obstacle(u32),
}

/// `perception/camera/detections`: what the pipeline found in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraDetections {
    /// Schema version.
    pub version: u16,
    /// Stamp of the frame (ns).
    pub stamp_ns: u64,
    /// The camera's name.
    pub camera: String,
    /// Blobs (a colour camera).
    pub blobs: Vec<BlobMsg>,
    /// Voxel centroids (m, robot frame; a depth camera).
    pub cloud_m: Vec<[f32; 3]>,
    /// The label of each cloud point.
    pub labels: Vec<PointLabel>,
    /// Frames used so far.
    pub frames: u64,
    /// Frames dropped so far (corrupt, wrong size, no reading, out of order).
    pub dropped: u64,
    /// Why the last was dropped.
    pub last_drop: String,
}

impl CameraDetections {
    fn check(&self) -> Result<(), ValidationError> {
        name(&self.camera)?;
        if self.blobs.len() > MAX_BLOBS {
            return Err(ValidationError::new("blobs", format!("{} entries, at most {MAX_BLOBS}", self.blobs.len())));
        }
        if self.cloud_m.len() > MAX_CLOUD_POINTS {
            return Err(ValidationError::new(
                "cloud_m",
                format!("{} points, at most {MAX_CLOUD_POINTS}", self.cloud_m.len()),
            ));
        }
        if self.labels.len() != self.cloud_m.len() {
            return Err(ValidationError::new(
                "labels",
                format!("{} labels for {} points", self.labels.len(), self.cloud_m.len()),
            ));
        }
        if let Some(i) = self.cloud_m.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(ValidationError::new(format!("cloud_m[{i}]"), format!("{:?} is not finite", self.cloud_m[i])));
        }
        for (i, b) in self.blobs.iter().enumerate() {
            if !b.centroid_px.iter().all(|x| x.is_finite()) {
                return Err(ValidationError::new(
                    format!("blobs[{i}].centroid_px"),
                    format!("{:?} is not finite", b.centroid_px),
                ));
            }
            if b.class.len() > MAX_CAMERA_NAME {
                return Err(ValidationError::new(
                    format!("blobs[{i}].class"),
                    format!("{} bytes, at most {MAX_CAMERA_NAME}", b.class.len()),
                ));
            }
        }
        if self.last_drop.len() > 1024 {
            return Err(ValidationError::new("last_drop", format!("{} bytes, at most 1024", self.last_drop.len())));
        }
        Ok(())
    }
}

message!(CameraImage, "veer.CameraImage");
message!(CameraDetections, "veer.CameraDetections");
