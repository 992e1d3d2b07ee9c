//! What the obstacle camera shows the viewer and the recorder: its last frame as a
//! [`CameraImage`] (JPEG for colour, 16-bit PNG for depth; raw RGB8 and 16-bit depth with
//! `--image-encoding raw`), and what the pipeline found in
//! it as [`CameraDetections`] (blobs with their class and id; the voxel cloud labelled
//! robot, noise or obstacle id), with the frames used and dropped.

use protocol::{BlobMsg, CameraDetections, CameraImage, ImageEncoding, PointLabel, SCHEMA_VERSION};
use vision::{CloudLabel, DepthOutput, TableOutput};

use crate::frames::Frame;

/// JPEG quality of published colour frames.
const JPEG_QUALITY: u8 = 85;

/// The detections of a table frame; `class_name` names a class index.
pub(crate) fn of_table(out: &TableOutput, class_name: impl Fn(usize) -> String) -> Vec<BlobMsg> {
    out.blobs
        .iter()
        .zip(&out.blob_ids)
        .take(protocol::MAX_BLOBS)
        .map(|(b, id)| BlobMsg {
            class: class_name(b.class),
            id: *id,
            centroid_px: b.centroid_px,
            bounds_px: b.bounds_px,
            area_px: b.area_px,
        })
        .collect()
}

/// The labelled cloud of a depth frame (at most `protocol::MAX_CLOUD_POINTS` points).
pub(crate) fn of_depth(out: &DepthOutput) -> (Vec<[f32; 3]>, Vec<PointLabel>) {
    let n = out.cloud_m.len().min(protocol::MAX_CLOUD_POINTS);
    let labels = out.labels[..n]
        .iter()
        .map(|l| match l {
            CloudLabel::Robot => PointLabel::Robot,
            CloudLabel::Noise => PointLabel::Noise,
            CloudLabel::Obstacle(id) => PointLabel::Obstacle(*id),
        })
        .collect();
    (out.cloud_m[..n].to_vec(), labels)
}

/// Empty detections of `camera`.
pub(crate) fn empty(camera: &str) -> CameraDetections {
    CameraDetections {
        version: SCHEMA_VERSION,
        stamp_ns: 0,
        camera: camera.into(),
        blobs: Vec::new(),
        cloud_m: Vec::new(),
        labels: Vec::new(),
        frames: 0,
        dropped: 0,
        last_drop: String::new(),
    }
}

/// A frame as an image message: raw (RGB8, the pixels moved in; 16-bit depth, little
/// endian) or compressed (JPEG q85 colour, 16-bit PNG depth); an encoding failure is
/// reported by the caller.
pub(crate) fn image(frame: Frame, stamp_ns: u64, camera: &str, raw: bool) -> Result<CameraImage, String> {
    match frame {
        Frame::Color(img) if raw => {
            let size = [img.width(), img.height()];
            Ok(CameraImage::new(stamp_ns, camera, ImageEncoding::Rgb8, size, img.into_raw()))
        }
        Frame::Color(img) => {
            let data = vision::frame::encode_jpeg(&img, JPEG_QUALITY).map_err(|e| e.to_string())?;
            Ok(CameraImage::new(stamp_ns, camera, ImageEncoding::Jpeg, [img.width(), img.height()], data))
        }
        Frame::Depth(d) if raw => {
            Ok(CameraImage::new(stamp_ns, camera, ImageEncoding::Mono16, [d.width_px, d.height_px], d.to_le_bytes()))
        }
        Frame::Depth(d) => {
            let data = vision::frame::encode_depth(&d).map_err(|e| e.to_string())?;
            Ok(CameraImage::new(stamp_ns, camera, ImageEncoding::Png, [d.width_px, d.height_px], data))
        }
    }
}
