//! The pixel loop of a depth frame ([`super::DepthPipeline::process`]): each reading → its
//! point in the robot frame → the crop → the self-filter → its voxel, in bands of rows that
//! can run on two threads and merge into one scan's voxels.

use nalgebra::Vector3;

use super::{DepthParams, KeyMap, PixelClass, Voxel, cell, key};
use crate::camera::{Camera, Capsule};

/// The voxels of a scan: each voxel's key, in the order first seen, and its index by key.
#[derive(Debug, Clone, Default)]
pub(super) struct Voxels {
    pub(super) index: KeyMap<usize>,
    pub(super) list: Vec<Voxel>,
    pub(super) keys: Vec<u64>,
    /// The voxel the last point went to.
    pub(super) last: usize,
}

impl Voxels {
    pub(super) fn clear(&mut self) {
        self.index.clear();
        self.list.clear();
        self.keys.clear();
        self.last = 0;
    }

    /// Add point `p` to the voxel of key `kv`. Neighbouring pixels mostly fall in one voxel
    /// (a 2 cm voxel is ~7 px wide at 1.5 m), so the last one found is tried first.
    fn add(&mut self, kv: u64, p: &Vector3<f64>, robot: bool) {
        let vi = match self.keys.get(self.last) {
            Some(&k) if k == kv => self.last,
            _ => {
                let n = self.list.len();
                let vi = *self.index.entry(kv).or_insert(n);
                if vi == n {
                    self.list.push(Voxel { sum: Vector3::zeros(), n: 0, robot });
                    self.keys.push(kv);
                }
                self.last = vi;
                vi
            }
        };
        let vx = &mut self.list[vi];
        vx.sum += p;
        vx.n += 1;
    }

    /// Take in `later`'s voxels (of rows after this one's), emptying it.
    pub(super) fn merge(&mut self, later: &mut Voxels) {
        for (kv, v) in later.keys.iter().zip(&later.list) {
            let n = self.list.len();
            let vi = *self.index.entry(*kv).or_insert(n);
            if vi == n {
                self.list.push(*v);
                self.keys.push(*kv);
            } else {
                self.list[vi].sum += v.sum;
                self.list[vi].n += v.n;
            }
        }
        later.clear();
    }
}

/// What a scan of a depth frame's pixels needs: the camera, the crop, the robot.
pub(super) struct Scan<'a> {
    pub(super) k: crate::Intrinsics,
    pub(super) rot: nalgebra::Matrix3<f64>,
    pub(super) t: Vector3<f64>,
    pub(super) lo: Vector3<f64>,
    pub(super) hi: Vector3<f64>,
    pub(super) min_mm: u16,
    pub(super) max_mm: u16,
    pub(super) stride: u32,
    pub(super) voxel_m: f64,
    pub(super) self_filter: bool,
    pub(super) margin_m: f64,
    pub(super) robot: &'a [Capsule],
    pub(super) bounds: &'a [(Vector3<f64>, Vector3<f64>)],
    /// The box of each [`GROUP`] consecutive capsules' boxes.
    pub(super) groups: &'a [(Vector3<f64>, Vector3<f64>)],
    /// Per pixel, the readings in range whose point may be in the crop (never 0).
    pub(super) crop_mm: &'a [[u16; 2]],
    pub(super) mm: &'a [u16],
}

/// For each pixel the readings (mm, a millimetre wider each side than exact) whose point
/// can lie inside the crop: along the pixel's ray the crop box is one interval of depth
/// (the slab method), so a reading outside it is cropped without computing its point —
/// most of a frame is floor and background. Readings inside are then tested exactly, so
/// what is cropped does not change.
pub(super) fn crop_depths(camera: &Camera, p: &DepthParams) -> Vec<[u16; 2]> {
    let k = camera.intrinsics;
    let (rot, t) = (camera.pose.rotation.matrix(), camera.pose.position_m);
    let mut out = Vec::with_capacity((k.width_px * k.height_px) as usize);
    for v in 0..k.height_px {
        for u in 0..k.width_px {
            // The point of depth z (m) is t + z·r.
            let r = rot * Vector3::new((u as f64 + 0.5 - k.cx_px) / k.fx_px, (v as f64 + 0.5 - k.cy_px) / k.fy_px, 1.0);
            let (mut z0, mut z1) = (0.0f64, f64::INFINITY);
            for i in 0..3 {
                let (lo, hi) = (p.crop_min_m[i] - t[i], p.crop_max_m[i] - t[i]);
                if r[i].abs() < 1e-12 {
                    if lo > 0.0 || hi < 0.0 {
                        z1 = -1.0;
                    }
                } else {
                    let (a, b) = (lo / r[i], hi / r[i]);
                    z0 = z0.max(a.min(b));
                    z1 = z1.min(a.max(b));
                }
            }
            out.push(if z0 > z1 {
                [1, 0]
            } else {
                let mm = |z: f64| (z * 1e3).clamp(0.0, 65535.0);
                [(mm(z0).floor() - 1.0).max(0.0) as u16, (mm(z1).ceil() + 1.0).min(65535.0) as u16]
            });
        }
    }
    out
}

/// Capsules tried together by the self-filter (an arm's links come one after another).
pub(super) const GROUP: usize = 4;

impl Scan<'_> {
    /// The row where the second of two bands starts: a scanned row (a multiple of the
    /// stride) with about half the readings that may lie in the crop above it (a reading
    /// out of range or of the floor costs next to nothing, so halving the rows would not
    /// halve the work).
    pub(super) fn halfway(&self) -> u32 {
        let (w, s) = (self.k.width_px as usize, self.stride as usize);
        // Readings that may be in the crop (the costly ones); every 4th of a row is a fair
        // sample of it, at a quarter of the cost.
        let costly = |row: usize| {
            (row * w..(row + 1) * w)
                .step_by(4 * s)
                .filter(|&i| {
                    let (d, [near, far]) = (self.mm[i], self.crop_mm[i]);
                    d >= near && d <= far
                })
                .count()
        };
        let per_row: Vec<usize> = (0..self.k.height_px as usize).step_by(s).map(costly).collect();
        let total: usize = per_row.iter().sum();
        let mut above = 0;
        for (i, n) in per_row.iter().enumerate() {
            if 2 * above >= total {
                return (i * s) as u32;
            }
            above += n;
        }
        self.k.height_px
    }

    /// Rows `rows` (their first a multiple of the stride) into `classes` (those rows'
    /// pixels, all `None` on entry) and `voxels` (cleared first); the points, those in the
    /// crop, those of the robot.
    pub(super) fn band(
        &self,
        rows: std::ops::Range<u32>,
        classes: &mut [PixelClass],
        voxels: &mut Voxels,
    ) -> [usize; 3] {
        voxels.clear();
        let k = &self.k;
        let mut at = Point { first: (rows.start * k.width_px) as usize, counts: [0; 3], last_hit: usize::MAX };
        let (w, s) = (k.width_px as usize, self.stride as usize);
        for v in rows.step_by(s) {
            let yc = (v as f64 + 0.5 - k.cy_px) / k.fy_px;
            let row = v as usize * w;
            if s > 1 {
                for u in (0..w).step_by(s) {
                    self.pixel(row + u, u, yc, classes, voxels, &mut at);
                }
                continue;
            }
            // Blocks of a row first tested without branches (it vectorizes): the readings in
            // range are counted and marked cropped, and a block with no reading that may be
            // in the crop (most of a frame: floor, background) is done.
            const BLOCK: usize = 16;
            for b in (0..w).step_by(BLOCK) {
                let n = BLOCK.min(w - b);
                let (i0, ds, cs) = (row + b, &self.mm[row + b..row + b + n], &self.crop_mm[row + b..row + b + n]);
                let mut maybe = false;
                for ((c, &d), &[near, far]) in classes[i0 - at.first..][..n].iter_mut().zip(ds).zip(cs) {
                    let in_range = (d != 0) & (d >= self.min_mm) & (d <= self.max_mm);
                    at.counts[0] += usize::from(in_range);
                    *c = if in_range { PixelClass::Cropped } else { PixelClass::None };
                    maybe |= (d >= near) & (d <= far);
                }
                if maybe {
                    for j in 0..n {
                        let [near, far] = cs[j];
                        if ds[j] >= near && ds[j] <= far {
                            self.in_crop(i0 + j, b + j, yc, classes, voxels, &mut at);
                        }
                    }
                }
            }
        }
        at.counts
    }

    /// Pixel `idx` (column `u`, `yc` its row's ray) of a strided scan.
    fn pixel(&self, idx: usize, u: usize, yc: f64, classes: &mut [PixelClass], voxels: &mut Voxels, at: &mut Point) {
        let d = self.mm[idx];
        if d == 0 || d < self.min_mm || d > self.max_mm {
            return;
        }
        at.counts[0] += 1;
        let [near, far] = self.crop_mm[idx];
        if d < near || d > far {
            classes[idx - at.first] = PixelClass::Cropped;
            return;
        }
        self.in_crop(idx, u, yc, classes, voxels, at);
    }

    /// Pixel `idx`, a reading in range that may be in the crop: the exact crop, the
    /// self-filter, its voxel.
    fn in_crop(&self, idx: usize, u: usize, yc: f64, classes: &mut [PixelClass], voxels: &mut Voxels, at: &mut Point) {
        let k = &self.k;
        let z = self.mm[idx] as f64 * 1e-3;
        let pc = Vector3::new((u as f64 + 0.5 - k.cx_px) / k.fx_px * z, yc * z, z);
        let pr = self.rot * pc + self.t;
        if (0..3).any(|i| pr[i] < self.lo[i] || pr[i] > self.hi[i]) {
            classes[idx - at.first] = PixelClass::Cropped;
            return;
        }
        at.counts[1] += 1;
        let inside = |(bl, bh): &(Vector3<f64>, Vector3<f64>)| (0..3).all(|i| pr[i] >= bl[i] && pr[i] <= bh[i]);
        let near = |j: usize| {
            let c = &self.robot[j];
            inside(&self.bounds[j]) && c.segment_distance(&pr) <= c.radius_m + self.margin_m
        };
        // The capsule that held the last robot point first (neighbouring pixels see the same
        // link), then the capsules in groups of consecutive links (an arm's chain), each
        // group's box tried first: most points are near no arm. The order does not change
        // the answer.
        let last_hit = &mut at.last_hit;
        let is_robot = self.self_filter
            && ((*last_hit < self.robot.len() && near(*last_hit))
                || self.groups.iter().enumerate().any(|(g, group_box)| {
                    inside(group_box)
                        && (g * GROUP..((g + 1) * GROUP).min(self.robot.len())).any(|j| {
                            let hit = near(j);
                            if hit {
                                *last_hit = j;
                            }
                            hit
                        })
                }));
        classes[idx - at.first] = if is_robot { PixelClass::Robot } else { PixelClass::Kept };
        at.counts[2] += usize::from(is_robot);
        voxels.add(key(cell(&pr, self.voxel_m)) ^ u64::from(is_robot) << 63, &pr, is_robot);
    }
}

/// Where a band's scan is: its first pixel, its counts (points, in the crop, robot), the
/// capsule of the last robot point.
struct Point {
    first: usize,
    counts: [usize; 3],
    last_hit: usize,
}
