//! # vision — obstacles from cameras
//!
//! The camera paths of the paper's experiments (Figs. 15 and 19: "a USB webcam recognizes
//! the scene and outputs the position of all the obstacles"; the dual-LWR cell's Kinect),
//! as pure functions of a frame and, for depth, of the robot's own capsules:
//!
//! - [`table`]: a colour frame → HSV segmentation per obstacle class ([`color`]), opening
//!   and closing, connected components → blobs → the table plane through a homography
//!   ([`homography`], fitted by [`calibration`]) → tracks with stable ids and velocities
//!   ([`track`]) → obstacles in the robot frame;
//! - [`depth`]: a depth frame (16-bit, mm) → points in the robot frame ([`camera`]) →
//!   workspace crop → robot self-filter → voxel downsampling → Euclidean clusters →
//!   obstacles (spheres, boxes or hulls);
//! - [`render`]: ground truth made by the project — colour frames of a table with discs and
//!   depth frames of solids and of the robot's links, through a known camera, with noise,
//!   blur, uneven lighting and occlusion — for the tests, the benchmarks and the simulated
//!   camera of the scenarios;
//! - [`frame`]: decoding and encoding (PNG, JPEG, 16-bit PNG depth) with errors that say
//!   what was wrong.
//!
//! Units: metres, radians, seconds; pixels are named `_px`. Image coordinates: `u` right,
//! `v` down, the centre of the top-left pixel at (0.5, 0.5). The camera frame is OpenCV's:
//! x right, y down, z forward.

mod bands;
pub mod calibration;
pub mod camera;
pub mod color;
pub mod depth;
pub mod frame;
pub mod homography;
pub mod render;
mod rng;
pub mod table;
pub mod track;

pub use calibration::{Calibration, CalibrationError, CalibrationInput};
pub use camera::{Camera, CameraPose, Capsule, Intrinsics};
pub use color::{Blob, BlobDetector, BlobParams, ColorClass};
pub use depth::{CloudLabel, ClusterShape, DepthError, DepthOutput, DepthParams, DepthPipeline, PixelClass};
pub use frame::{DepthFrame, FrameError};
pub use homography::{Homography, HomographyError};
pub use render::{DepthScene, Disc, Effects, Solid, TableScene, render_depth, render_table};
pub use rng::SplitMix64;
pub use table::{TableError, TableOutput, TableParams, TablePipeline, TableShape};
pub use track::{TrackParams, Tracker};
