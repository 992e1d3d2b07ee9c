//! The Kinect path: a depth frame (16-bit, mm) → points in the robot frame (the camera's
//! intrinsics and pose, [`crate::camera`]) → the workspace crop (an axis-aligned box) →
//! the **robot self-filter** (points within `self_margin_m` of the surface of one of the
//! arms' capsules at the current state are the robot, not an obstacle) → voxel
//! downsampling (the centroid of the points in each `voxel_m` cube) → Euclidean clusters
//! (voxels closer than `cluster_tolerance_m` are connected; a grid of that cell size makes
//! the neighbour search constant time) → obstacles with ids and velocities from a 3-D
//! tracker ([`crate::track`]).
//!
//! A depth camera sees only the front of an object: each cluster's volume is its visible
//! surface swept `hidden_depth_m` further along the viewing rays; clusters whose swept
//! volumes' boxes overlap are one object seen in pieces (partly hidden by an arm) and are
//! merged. The obstacle is that
//! volume's axis-aligned box, bounding sphere, or convex hull (of at most 64 of its
//! extreme points), as `shape` says.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Vector3;
use protocol::ObstacleMsg;
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Capsule};
use crate::frame::{DepthFrame, FrameError};
use crate::track::{Measurement, OutOfOrder, TrackParams, Tracker};

mod scan;
mod volume;
use scan::{GROUP, Scan, Voxels, crop_depths};
use volume::shape_of;

/// The shape reported for a cluster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ClusterShape {
    /// The axis-aligned bounding box.
    #[default]
    Box,
    /// The bounding sphere about the centroid.
    Sphere,
    /// The convex hull of extreme points.
    Hull,
}

/// Tunables of the depth pipeline (the `[depth]` table of a perception configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthParams {
    /// Nearest range used (m). Default 0.4 (the Kinect v1's minimum).
    pub min_range_m: f64,
    /// Farthest range used (m). Default 4.
    pub max_range_m: f64,
    /// Workspace crop, lower corner (m, robot frame). Default (−1.5, −1.5, 0.02): above the
    /// floor or table the robots stand on.
    pub crop_min_m: [f64; 3],
    /// Workspace crop, upper corner (m). Default (1.5, 1.5, 2).
    pub crop_max_m: [f64; 3],
    /// Remove the robot's own points. Default true (off only to see what it does).
    pub self_filter: bool,
    /// Points within this distance of an arm capsule's surface are the robot (m). Default 0.03.
    pub self_margin_m: f64,
    /// Voxel edge (m). Default 0.02.
    pub voxel_m: f64,
    /// Voxels closer than this are one cluster (m). Default 0.045 (diagonal neighbours of
    /// 2 cm voxels connect, a 1 cm gap does not split an object).
    pub cluster_tolerance_m: f64,
    /// Clusters with fewer voxels are noise. Default 4.
    pub min_cluster_voxels: usize,
    /// At most this many clusters, the largest first. Default 64.
    pub max_clusters: usize,
    /// Assumed depth of what the camera cannot see behind a surface (m). Default 0.05.
    pub hidden_depth_m: f64,
    /// Reported shape. Default box.
    pub shape: ClusterShape,
    /// Use every n-th pixel in u and v. Default 1.
    pub stride_px: u32,
    /// Cluster tracking (ids and velocities); its `id_base` defaults to 2000 here.
    pub track: TrackParams,
}

impl Default for DepthParams {
    fn default() -> Self {
        Self {
            min_range_m: 0.4,
            max_range_m: 4.0,
            crop_min_m: [-1.5, -1.5, 0.02],
            crop_max_m: [1.5, 1.5, 2.0],
            self_filter: true,
            self_margin_m: 0.03,
            voxel_m: 0.02,
            cluster_tolerance_m: 0.045,
            min_cluster_voxels: 4,
            max_clusters: 64,
            hidden_depth_m: 0.05,
            shape: ClusterShape::Box,
            stride_px: 1,
            track: TrackParams {
                gate_m: 0.1,
                min_hits: 1,
                occluded_area_ratio: 0.0,
                id_base: 2000,
                ..TrackParams::default()
            },
        }
    }
}

impl DepthParams {
    /// Check every value; the message names the offending one.
    pub fn validate(&self) -> Result<(), String> {
        self.track.validate()?;
        for (name, v) in [
            ("min_range_m", self.min_range_m),
            ("voxel_m", self.voxel_m),
            ("cluster_tolerance_m", self.cluster_tolerance_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be positive and finite"));
            }
        }
        for (name, v) in [("self_margin_m", self.self_margin_m), ("hidden_depth_m", self.hidden_depth_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v} must be finite and not negative"));
            }
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > self.min_range_m) {
            return Err(format!("max_range_m = {} must exceed min_range_m = {}", self.max_range_m, self.min_range_m));
        }
        for i in 0..3 {
            if !(self.crop_min_m[i].is_finite()
                && self.crop_max_m[i].is_finite()
                && self.crop_min_m[i] < self.crop_max_m[i])
            {
                return Err(format!(
                    "crop_min_m {:?} must lie below crop_max_m {:?}",
                    self.crop_min_m, self.crop_max_m
                ));
            }
        }
        if self.stride_px == 0 {
            return Err("stride_px must be at least 1".into());
        }
        Ok(())
    }
}

/// What became of one pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum PixelClass {
    /// No reading, out of range, or skipped by the stride.
    #[default]
    None = 0,
    /// Outside the workspace crop.
    Cropped = 1,
    /// The robot (removed by the self-filter).
    Robot = 2,
    /// Kept: an obstacle candidate.
    Kept = 3,
}

/// A point of the output cloud (for the viewer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudLabel {
    /// The robot.
    Robot,
    /// Kept but in no cluster (noise, too small).
    Noise,
    /// Of the obstacle with this id.
    Obstacle(u32),
}

/// What one depth frame gave.
#[derive(Debug, Clone, Default)]
pub struct DepthOutput {
    /// The obstacles (robot frame).
    pub obstacles: Vec<ObstacleMsg>,
    /// The voxel centroids (m, robot frame), robot voxels included.
    pub cloud_m: Vec<[f32; 3]>,
    /// The label of each cloud point.
    pub labels: Vec<CloudLabel>,
    /// Pixels with a reading in range.
    pub points: usize,
    /// Of those, inside the crop.
    pub in_crop: usize,
    /// Of those, the robot.
    pub robot: usize,
}

/// A fast hasher for voxel keys (a multiplicative hash; keys are already well spread).
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ *b as u64).wrapping_mul(0x100_0000_01B3);
        }
    }
    fn write_u64(&mut self, k: u64) {
        self.0 = (k ^ (k >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    }
}

type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

fn key(c: [i64; 3]) -> u64 {
    let m = (1u64 << 21) - 1;
    ((c[0] as u64) & m) | (((c[1] as u64) & m) << 21) | (((c[2] as u64) & m) << 42)
}

/// The readings in range (mm): `[min, max]`.
fn range_mm(p: &DepthParams) -> (u16, u16) {
    ((p.min_range_m * 1e3).ceil() as u16, (p.max_range_m * 1e3).min(65535.0) as u16)
}

fn cell(p: &Vector3<f64>, size: f64) -> [i64; 3] {
    [floor(p.x / size), floor(p.y / size), floor(p.z / size)]
}

/// `x.floor() as i64` without the call into libm that `floor` is on a baseline x86-64
/// (it is per point of a depth frame), for the finite values of a scene.
fn floor(x: f64) -> i64 {
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

#[derive(Debug, Clone, Copy)]
struct Voxel {
    sum: Vector3<f64>,
    n: u32,
    robot: bool,
}

/// Depth frames in, obstacles out; keeps its buffers and cluster tracks between frames.
#[derive(Debug, Clone)]
pub struct DepthPipeline {
    camera: Camera,
    params: DepthParams,
    pixel_class: Vec<PixelClass>,
    /// The frame's voxels (the first band's, the second merged in).
    voxels: Voxels,
    /// The second band's voxels.
    band: Voxels,
    /// Bands scanned at once (2 on a machine of two cores or more).
    threads: usize,
    /// Per pixel, the readings (mm) in range whose point may lie in the crop
    /// ([`crop_depths`] within the range; never 0, no reading).
    crop_mm: Vec<[u16; 2]>,
    grid: KeyMap<Vec<usize>>,
    cluster_of: Vec<u32>,
    tracker: Tracker<3>,
    meas: Vec<Measurement<3>>,
    clusters: Vec<Vec<usize>>,
    out: DepthOutput,
}

impl DepthPipeline {
    /// A pipeline for `camera` (its intrinsics set the frame size).
    pub fn new(camera: Camera, params: DepthParams) -> Result<Self, String> {
        camera.intrinsics.validate()?;
        params.validate()?;
        let (min_mm, max_mm) = range_mm(&params);
        let crop_mm =
            crop_depths(&camera, &params).into_iter().map(|[n, f]| [n.max(min_mm).max(1), f.min(max_mm)]).collect();
        let tracker = Tracker::new(params.track.clone());
        Ok(Self {
            camera,
            params,
            pixel_class: Vec::new(),
            voxels: Voxels::default(),
            band: Voxels::default(),
            threads: crate::bands::default_threads(),
            crop_mm,
            grid: KeyMap::default(),
            cluster_of: Vec::new(),
            tracker,
            meas: Vec::new(),
            clusters: Vec::new(),
            out: DepthOutput::default(),
        })
    }

    /// Scan a frame's pixels on `n` threads (1 or 2; by default 2 where the machine has two
    /// cores): the same voxels, obstacles and pixel classes either way.
    pub fn with_threads(mut self, n: usize) -> Self {
        self.threads = n.clamp(1, 2);
        self
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// What became of each pixel in the last frame (row-major).
    pub fn pixel_classes(&self) -> &[PixelClass] {
        &self.pixel_class
    }

    /// Process the frame taken at `stamp_ns` with the robot's capsules at that time.
    ///
    /// The pixels are scanned in two bands of rows on two threads where the machine has
    /// two cores; the second band's voxels are then merged into the first's in the order
    /// they were first seen, so the voxels (and all that follows) are those of one scan in
    /// row order — the centroids' sums differ only by rounding.
    pub fn process(
        &mut self,
        frame: &DepthFrame,
        stamp_ns: u64,
        robot: &[Capsule],
    ) -> Result<&DepthOutput, DepthError> {
        let k = self.camera.intrinsics;
        frame.check("depth frame", k.width_px, k.height_px)?;
        let p = &self.params;
        let bounds: Vec<(Vector3<f64>, Vector3<f64>)> = robot.iter().map(|c| c.bounds(p.self_margin_m)).collect();
        let groups: Vec<(Vector3<f64>, Vector3<f64>)> =
            bounds.chunks(GROUP).map(|g| g.iter().fold(g[0], |(lo, hi), (l, h)| (lo.inf(l), hi.sup(h)))).collect();
        let (min_mm, max_mm) = range_mm(p);
        let scan = Scan {
            k,
            rot: *self.camera.pose.rotation.matrix(),
            t: self.camera.pose.position_m,
            lo: Vector3::from(p.crop_min_m),
            hi: Vector3::from(p.crop_max_m),
            min_mm,
            max_mm,
            stride: p.stride_px,
            voxel_m: p.voxel_m,
            self_filter: p.self_filter,
            margin_m: p.self_margin_m,
            robot,
            bounds: &bounds,
            groups: &groups,
            crop_mm: &self.crop_mm,
            mm: &frame.mm,
        };
        self.pixel_class.clear();
        self.pixel_class.resize(frame.mm.len(), PixelClass::None);
        let rows = k.height_px;
        let split = if self.threads > 1 && rows >= 64 { scan.halfway() } else { rows };
        let (classes_a, classes_b) = self.pixel_class.split_at_mut((split * k.width_px) as usize);
        let (a, b) = (&mut self.voxels, &mut self.band);
        let counts = if split < rows {
            let (mine, theirs) =
                crate::bands::both(|| scan.band(0..split, classes_a, a), || scan.band(split..rows, classes_b, b));
            [mine[0] + theirs[0], mine[1] + theirs[1], mine[2] + theirs[2]]
        } else {
            scan.band(0..rows, classes_a, a)
        };
        a.merge(b);
        self.cluster(stamp_ns)?;
        let out = &mut self.out;
        [out.points, out.in_crop, out.robot] = counts;
        Ok(&self.out)
    }

    fn cluster(&mut self, stamp_ns: u64) -> Result<(), DepthError> {
        let p = &self.params;
        let tol = p.cluster_tolerance_m;
        self.grid.clear();
        let centroid = |v: &Voxel| v.sum / v.n as f64;
        for (i, v) in self.voxels.list.iter().enumerate() {
            if !v.robot {
                self.grid.entry(key(cell(&centroid(v), tol))).or_default().push(i);
            }
        }
        self.cluster_of.clear();
        self.cluster_of.resize(self.voxels.list.len(), u32::MAX);
        self.clusters.clear();
        let mut stack = Vec::new();
        for seed in 0..self.voxels.list.len() {
            if self.voxels.list[seed].robot || self.cluster_of[seed] != u32::MAX {
                continue;
            }
            let c = self.clusters.len() as u32;
            let mut members = Vec::new();
            self.cluster_of[seed] = c;
            stack.push(seed);
            while let Some(i) = stack.pop() {
                members.push(i);
                let pi = centroid(&self.voxels.list[i]);
                let g = cell(&pi, tol);
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            let Some(list) = self.grid.get(&key([g[0] + dx, g[1] + dy, g[2] + dz])) else { continue };
                            for &j in list {
                                if self.cluster_of[j] == u32::MAX
                                    && (centroid(&self.voxels.list[j]) - pi).norm_squared() <= tol * tol
                                {
                                    self.cluster_of[j] = c;
                                    stack.push(j);
                                }
                            }
                        }
                    }
                }
            }
            self.clusters.push(members);
        }
        self.merge_overlapping();
        let p = &self.params;
        // Largest first; small ones are noise.
        let mut order: Vec<usize> =
            (0..self.clusters.len()).filter(|&c| self.clusters[c].len() >= p.min_cluster_voxels).collect();
        order.sort_by(|&a, &b| self.clusters[b].len().cmp(&self.clusters[a].len()).then(a.cmp(&b)));
        order.truncate(p.max_clusters);
        self.meas.clear();
        for &c in &order {
            let (sum, n) = self.clusters[c]
                .iter()
                .fold((Vector3::zeros(), 0u32), |(s, n), &i| (s + self.voxels.list[i].sum, n + self.voxels.list[i].n));
            let m = sum / n.max(1) as f64;
            self.meas.push(Measurement {
                class: 0,
                position_m: m.into(),
                area_m2: self.clusters[c].len() as f64,
                clipped: false,
            });
        }
        self.tracker.update(stamp_ns, &self.meas)?;
        let mut id_of = vec![None; self.clusters.len()];
        let out = &mut self.out;
        out.obstacles.clear();
        for t in self.tracker.reported() {
            let Some(mi) = t.measurement else { continue };
            let c = order[mi];
            id_of[c] = Some(t.id);
            let (shape, position) = shape_of(p, &self.camera, &self.clusters[c], &self.voxels.list);
            out.obstacles.push(ObstacleMsg {
                id: t.id,
                shape,
                position_m: position.into(),
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                velocity_m_s: t.velocity_m_s.into(),
            });
        }
        out.cloud_m.clear();
        out.labels.clear();
        for (i, v) in self.voxels.list.iter().enumerate() {
            let c = centroid(v);
            out.cloud_m.push([c.x as f32, c.y as f32, c.z as f32]);
            out.labels.push(if v.robot {
                CloudLabel::Robot
            } else {
                match id_of.get(self.cluster_of[i] as usize).copied().flatten() {
                    Some(id) => CloudLabel::Obstacle(id),
                    None => CloudLabel::Noise,
                }
            });
        }
        Ok(())
    }
}

/// Why a depth frame was not used.
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    /// The frame does not fit the camera, or has no reading.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// Frames out of order.
    #[error(transparent)]
    Order(#[from] OutOfOrder),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every reading whose point is in the crop lies in its pixel's interval, and most
    /// outside are left out by it.
    #[test]
    fn the_crop_intervals_hold_every_point_in_the_crop() {
        let pose = crate::CameraPose::look_at(Vector3::new(2.2, 0.0, 1.1), Vector3::new(0.2, 0.0, 0.5), Vector3::z())
            .expect("pose");
        let cam = Camera { intrinsics: crate::Intrinsics::KINECT_V1, pose };
        let p = DepthParams::default();
        let table = crop_depths(&cam, &p);
        let k = cam.intrinsics;
        let (rot, t) = (cam.pose.rotation.matrix(), cam.pose.position_m);
        let (lo, hi) = (Vector3::from(p.crop_min_m), Vector3::from(p.crop_max_m));
        let (mut inside, mut left_out, mut outside) = (0, 0, 0);
        for idx in (0..table.len()).step_by(37) {
            let (u, v) = (idx as u32 % k.width_px, idx as u32 / k.width_px);
            for d in (1..8000u16).step_by(3) {
                let z = d as f64 * 1e-3;
                let pc =
                    Vector3::new((u as f64 + 0.5 - k.cx_px) / k.fx_px * z, (v as f64 + 0.5 - k.cy_px) / k.fy_px * z, z);
                let pr = rot * pc + t;
                let in_crop = (0..3).all(|i| pr[i] >= lo[i] && pr[i] <= hi[i]);
                let [near, far] = table[idx];
                let in_interval = near <= d && d <= far;
                if in_crop {
                    inside += 1;
                    assert!(in_interval, "pixel ({u}, {v}) at {d} mm: in the crop, outside [{near}, {far}]");
                } else {
                    outside += 1;
                    left_out += usize::from(!in_interval);
                }
            }
        }
        assert!(inside > 10_000, "{inside} readings in the crop");
        assert!(left_out as f64 > 0.999 * outside as f64, "{left_out} of {outside} outside readings left out");
    }

    #[test]
    fn floor_is_libm_floor_on_scene_values() {
        for x in [-3.0, -2.5, -1e-12, -0.0, 0.0, 1e-12, 0.999_999, 1.0, 2.5, 1_234.000_001, -1_234.000_001] {
            assert_eq!(floor(x), x.floor() as i64, "{x}");
        }
        let mut x = -40.0;
        while x < 40.0 {
            assert_eq!(floor(x), x.floor() as i64, "{x}");
            x += 0.013_7;
        }
    }
}
