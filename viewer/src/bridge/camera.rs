//! The obstacle camera in the viewer: its frames (the `camera` tab: a JPEG or PNG colour
//! frame, or a 16-bit depth frame in millimetres) with the blobs found (boxes labelled with
//! class and obstacle id), and the depth point cloud in the 3D scene, each point coloured by
//! the obstacle it belongs to, the robot's own points grey, the rest dark.

use protocol::{CameraDetections, CameraImage, ImageEncoding, PointLabel};
use rerun::Color;

use super::Bridge;
use super::palette::{ARM_COLORS, GREY, rgb};
use crate::ViewerError;
use crate::layout;

/// Points kept but in no obstacle.
const NOISE: Color = rgb(70, 70, 80);

/// Frames of the camera logged in an in-process run: 5 a second of cell time (as
/// `veer perceive --image-rate-hz` publishes them).
const IMAGE_GAP_NS: u64 = 200_000_000;

impl Bridge {
    /// How often an in-process run should hand the camera's frames over (ns).
    pub fn camera_image_gap_ns(&self) -> u64 {
        IMAGE_GAP_NS
    }

    /// A frame of the obstacle camera.
    pub fn camera_image(&mut self, msg: &CameraImage) -> Result<(), ViewerError> {
        self.at(msg.stamp_ns);
        let size = [msg.width_px, msg.height_px];
        match msg.encoding {
            ImageEncoding::Jpeg => {
                self.rec.log(layout::CAMERA_IMAGE, &rerun::EncodedImage::from_file_contents(msg.data.clone()))?
            }
            ImageEncoding::Png if self.depth_camera => self.rec.log(
                layout::CAMERA_IMAGE,
                &rerun::EncodedDepthImage::from_file_contents(msg.data.clone()).with_meter(1000.0),
            )?,
            ImageEncoding::Png => {
                self.rec.log(layout::CAMERA_IMAGE, &rerun::EncodedImage::from_file_contents(msg.data.clone()))?
            }
            ImageEncoding::Rgb8 => {
                self.rec.log(layout::CAMERA_IMAGE, &rerun::Image::from_rgb24(msg.data.clone(), size))?
            }
            ImageEncoding::Mono16 => self.rec.log(
                layout::CAMERA_IMAGE,
                &rerun::DepthImage::new(
                    msg.data.clone(),
                    rerun::datatypes::ImageFormat::depth(size, rerun::ChannelDatatype::U16),
                )
                .with_meter(1000.0),
            )?,
        }
        self.rate(protocol::cell::CAMERA_IMAGE.suffix(), msg.stamp_ns)
    }

    /// What the camera's pipeline found in a frame.
    pub fn camera_detections(&mut self, msg: &CameraDetections) -> Result<(), ViewerError> {
        self.at(msg.stamp_ns);
        let colour = |id: u32| ARM_COLORS[(id as usize) % ARM_COLORS.len()];
        let mins: Vec<[f32; 2]> = msg.blobs.iter().map(|b| [b.bounds_px[0] as f32, b.bounds_px[1] as f32]).collect();
        let sizes: Vec<[f32; 2]> = msg
            .blobs
            .iter()
            .map(|b| [(b.bounds_px[2] + 1 - b.bounds_px[0]) as f32, (b.bounds_px[3] + 1 - b.bounds_px[1]) as f32])
            .collect();
        let labels: Vec<String> = msg
            .blobs
            .iter()
            .map(|b| match b.id {
                Some(id) => format!("{} #{id}", b.class),
                None => format!("{} (new)", b.class),
            })
            .collect();
        let colours: Vec<Color> = msg.blobs.iter().map(|b| b.id.map_or(GREY, colour)).collect();
        self.rec.log(
            layout::CAMERA_BLOBS,
            &rerun::Boxes2D::from_mins_and_sizes(mins, sizes).with_labels(labels).with_colors(colours),
        )?;
        if !msg.cloud_m.is_empty() || self.depth_camera {
            let colours: Vec<Color> = msg
                .labels
                .iter()
                .map(|l| match l {
                    PointLabel::Robot => GREY,
                    PointLabel::Noise => NOISE,
                    PointLabel::Obstacle(id) => colour(*id),
                })
                .collect();
            self.rec.log(
                layout::camera_cloud(),
                &rerun::Points3D::new(msg.cloud_m.iter().copied()).with_colors(colours).with_radii([0.008f32]),
            )?;
        }
        if msg.dropped > self.camera_dropped {
            self.camera_dropped = msg.dropped;
            let text = format!("camera: {} frame(s) dropped; last: {}", msg.dropped, msg.last_drop);
            self.event(msg.stamp_ns, "WARN", &text)?;
        }
        self.rate(protocol::cell::CAMERA_DETECTIONS.suffix(), msg.stamp_ns)
    }
}
