//! Ground truth made by the project: frames rendered by ray casting through a known
//! [`Camera`], for the tests, the benchmarks and the simulated cameras of the scenarios.
//!
//! - [`render_table`]: a table plane with coloured discs at known positions, the arm's
//!   links (grey capsules) in front of it, under uneven lighting (a linear fall-off across
//!   the image), 2 × 2 supersampled, then Gaussian pixel noise and a Gaussian blur;
//! - [`render_depth`]: the range to spheres, boxes and capsules, the robot's links and a
//!   floor, in millimetres with noise growing with the square of the range (as a
//!   structured-light sensor's), plus a label per pixel saying what it saw.
//!
//! Deterministic: the same scene and seed give the same bytes.

use image::RgbImage;
use nalgebra::{Rotation3, Vector3};

use crate::SplitMix64;
use crate::camera::{Camera, Capsule};
use crate::frame::DepthFrame;

/// A coloured disc lying on the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre (m, robot frame x, y).
    pub center_m: [f64; 2],
    /// Radius (m).
    pub radius_m: f64,
    /// Colour.
    pub rgb: [u8; 3],
}

/// Image effects of a rendered colour frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects {
    /// Pixel noise, standard deviation in 8-bit counts. Default 4.
    pub noise_sigma: f64,
    /// Blur, standard deviation (px); 0 for none. Default 0.8.
    pub blur_sigma_px: f64,
    /// Brightness lost from the top-left to the bottom-right corner (0–1). Default 0.35.
    pub lighting_falloff: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for Effects {
    fn default() -> Self {
        Self { noise_sigma: 4.0, blur_sigma_px: 0.8, lighting_falloff: 0.35, seed: 1 }
    }
}

/// A table seen from above.
#[derive(Debug, Clone, PartialEq)]
pub struct TableScene {
    /// Height of the table plane (m).
    pub table_z_m: f64,
    /// The table's colour. Default a light grey-beige (unsaturated: no class).
    pub table_rgb: [u8; 3],
    /// The discs.
    pub discs: Vec<Disc>,
    /// The arm's links, in front of the table.
    pub occluders: Vec<Capsule>,
    /// Effects.
    pub effects: Effects,
}

impl TableScene {
    /// An empty table at `table_z_m`.
    pub fn new(table_z_m: f64) -> Self {
        Self {
            table_z_m,
            table_rgb: [205, 198, 186],
            discs: Vec::new(),
            occluders: Vec::new(),
            effects: Effects::default(),
        }
    }
}

/// The first hit of a ray with a plane `z = h` (t > 0).
fn hit_plane(o: &Vector3<f64>, d: &Vector3<f64>, h: f64) -> Option<f64> {
    (d.z.abs() > 1e-12).then(|| (h - o.z) / d.z).filter(|&t| t > 0.0)
}

fn hit_sphere(o: &Vector3<f64>, d: &Vector3<f64>, c: &Vector3<f64>, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.norm_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    [-b - s, -b + s].into_iter().find(|&t| t > 0.0)
}

/// Ray–capsule (Quílez's closed form): the nearer of the cylinder body and the end caps.
fn hit_capsule(o: &Vector3<f64>, d: &Vector3<f64>, c: &Capsule) -> Option<f64> {
    let ba = c.b_m - c.a_m;
    let oa = o - c.a_m;
    let baba = ba.dot(&ba);
    if baba < 1e-18 {
        return hit_sphere(o, d, &c.a_m, c.radius_m);
    }
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let cc = baba * oaoa - baoa * baoa - c.radius_m * c.radius_m * baba;
    let h = b * b - a * cc;
    if h < 0.0 {
        return None;
    }
    if a > 1e-18 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t > 0.0 {
            return Some(t);
        }
    }
    let (s1, s2) = (hit_sphere(o, d, &c.a_m, c.radius_m), hit_sphere(o, d, &c.b_m, c.radius_m));
    match (s1, s2) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, y) => x.or(y),
    }
}

fn hit_box(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    c: &Vector3<f64>,
    half: &Vector3<f64>,
    r: &Rotation3<f64>,
) -> Option<f64> {
    let (ol, dl) = (r.inverse_transform_vector(&(o - c)), r.inverse_transform_vector(d));
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..3 {
        if dl[i].abs() < 1e-15 {
            if ol[i].abs() > half[i] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-half[i] - ol[i]) / dl[i], (half[i] - ol[i]) / dl[i]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t1 > 0.0).then_some(if t0 > 0.0 { t0 } else { t1 })
}

/// The pixel box (u0, v0, u1, v1; inclusive) the axis-aligned box `lo`–`hi` can cover: the
/// whole image when part of it is behind the camera, `None` when it is outside the image.
fn pixel_box(camera: &Camera, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<[u32; 4]> {
    let k = camera.intrinsics;
    let (w, h) = (k.width_px as f64, k.height_px as f64);
    let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for b in 0..8 {
        let p = Vector3::new(
            if b & 1 == 0 { lo.x } else { hi.x },
            if b & 2 == 0 { lo.y } else { hi.y },
            if b & 4 == 0 { lo.z } else { hi.z },
        );
        let Some([u, v]) = camera.project(&p) else { return Some([0, 0, k.width_px - 1, k.height_px - 1]) };
        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
    }
    if u1 < 0.0 || v1 < 0.0 || u0 >= w || v0 >= h {
        return None;
    }
    let clamp = |x: f64, m: f64| x.floor().clamp(0.0, m - 1.0) as u32;
    Some([clamp(u0 - 1.0, w), clamp(v0 - 1.0, h), clamp(u1 + 1.0, w), clamp(v1 + 1.0, h)])
}

/// Render the table scene. Each pixel tests only the discs and occluders whose projected
/// boxes hold it (at most 64 of each are drawn), 2 × 2 supersampled; the others see the
/// bare table.
pub fn render_table(camera: &Camera, scene: &TableScene) -> RgbImage {
    let k = camera.intrinsics;
    let (w, h) = (k.width_px, k.height_px);
    let e = scene.effects;
    let z = scene.table_z_m;
    let (nd, no) = (scene.discs.len().min(64), scene.occluders.len().min(64));
    // Per pixel, which discs (bit i) and occluders (bit i) may cover it.
    let mut disc_bits = vec![0u64; (w * h) as usize];
    let mut occ_bits = vec![0u64; (w * h) as usize];
    let mark = |bits: &mut [u64], i: usize, lo: Vector3<f64>, hi: Vector3<f64>| {
        if let Some([u0, v0, u1, v1]) = pixel_box(camera, &lo, &hi) {
            for v in v0..=v1 {
                for x in &mut bits[(v * w + u0) as usize..=(v * w + u1) as usize] {
                    *x |= 1 << i;
                }
            }
        }
    };
    for (i, d) in scene.discs.iter().take(nd).enumerate() {
        let r = d.radius_m;
        let (lo, hi) = (
            Vector3::new(d.center_m[0] - r, d.center_m[1] - r, z),
            Vector3::new(d.center_m[0] + r, d.center_m[1] + r, z),
        );
        mark(&mut disc_bits, i, lo, hi);
    }
    for (i, c) in scene.occluders.iter().take(no).enumerate() {
        let (lo, hi) = c.bounds(0.0);
        mark(&mut occ_bits, i, lo, hi);
    }
    let sample = |u: f64, v: f64, discs: u64, occluders: u64| -> [f64; 3] {
        let (o, d) = camera.ray(u, v);
        let mut t_occ = f64::INFINITY;
        let mut bits = occluders;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if let Some(t) = hit_capsule(&o, &d, &scene.occluders[i]) {
                t_occ = t_occ.min(t);
            }
        }
        let t_tab = hit_plane(&o, &d, z).unwrap_or(f64::INFINITY);
        let rgb = if t_occ < t_tab {
            [92, 94, 100]
        } else if t_tab.is_finite() {
            let p = o + d * t_tab;
            // The last disc drawn is on top.
            let mut top = scene.table_rgb;
            let mut bits = discs;
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let dc = &scene.discs[i];
                if (p.x - dc.center_m[0]).powi(2) + (p.y - dc.center_m[1]).powi(2) <= dc.radius_m * dc.radius_m {
                    top = dc.rgb;
                }
            }
            top
        } else {
            [40, 40, 40]
        };
        rgb.map(f64::from)
    };
    // Whether every ray meets the table (then a pixel of nothing is the table's colour): the
    // rays that do form a half-plane of the image, so the four corners decide.
    let all_table = [(0.0, 0.0), (w as f64, 0.0), (0.0, h as f64), (w as f64, h as f64)].iter().all(|&(u, v)| {
        let (o, d) = camera.ray(u, v);
        hit_plane(&o, &d, z).is_some()
    });
    let table = scene.table_rgb.map(f64::from);
    let mut rng = SplitMix64::new(e.seed);
    let mut img = RgbImage::new(w, h);
    const SUB: [f64; 2] = [0.25, 0.75];
    let out: &mut [u8] = &mut img;
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let (db, ob) = (disc_bits[i], occ_bits[i]);
            let sum = if db != 0 || ob != 0 {
                let mut sum = [0.0; 3];
                for sv in SUB {
                    for su in SUB {
                        let rgb = sample(u as f64 + su, v as f64 + sv, db, ob);
                        for c in 0..3 {
                            sum[c] += rgb[c] * 0.25;
                        }
                    }
                }
                sum
            } else if all_table {
                table
            } else {
                sample(u as f64 + 0.5, v as f64 + 0.5, 0, 0)
            };
            let light = 1.0 - e.lighting_falloff * (u as f64 / w as f64 + v as f64 / h as f64) / 2.0;
            for c in 0..3 {
                out[3 * i + c] = (sum[c] * light + e.noise_sigma * rng.normal() + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    }
    if e.blur_sigma_px > 0.0 {
        blur(&mut img, e.blur_sigma_px);
    }
    img
}

/// A separable Gaussian blur of standard deviation `sigma_px` (kernel radius ⌈3σ⌉ up to 8,
/// edges clamped, 16-bit fixed-point weights), in place.
fn blur(img: &mut RgbImage, sigma_px: f64) {
    let r = ((3.0 * sigma_px).ceil() as usize).clamp(1, 8);
    let g: Vec<f64> =
        (0..=2 * r).map(|i| (-((i as f64 - r as f64).powi(2)) / (2.0 * sigma_px * sigma_px)).exp()).collect();
    let total: f64 = g.iter().sum();
    let k: Vec<u32> = g.iter().map(|x| (x / total * 65536.0).round() as u32).collect();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let pass = |src: &[u8], dst: &mut [u8], n: usize, stride: usize, lines: usize, step: usize| {
        // `n` samples per line, `stride` bytes between samples, `step` between lines.
        let clamp: Vec<usize> =
            (0..n).flat_map(|x| (0..=2 * r).map(move |j| (x + j).saturating_sub(r).min(n - 1))).collect();
        for line in 0..lines {
            let base = line * step;
            for x in 0..n {
                let taps = &clamp[x * (2 * r + 1)..(x + 1) * (2 * r + 1)];
                let mut acc = [1u32 << 15; 3];
                for (kj, &xx) in k.iter().zip(taps) {
                    let i = base + xx * stride;
                    acc[0] += kj * src[i] as u32;
                    acc[1] += kj * src[i + 1] as u32;
                    acc[2] += kj * src[i + 2] as u32;
                }
                let i = base + x * stride;
                for c in 0..3 {
                    dst[i + c] = (acc[c] >> 16).min(255) as u8;
                }
            }
        }
    };
    let mut tmp = vec![0u8; w * h * 3];
    pass(img.as_raw(), &mut tmp, w, 3, h, 3 * w);
    // Vertically, whole rows at a time (cache friendly).
    let row = 3 * w;
    let mut acc = vec![0u32; row];
    let out: &mut [u8] = img;
    for y in 0..h {
        acc.fill(1 << 15);
        for (j, kj) in k.iter().enumerate() {
            let yy = (y + j).saturating_sub(r).min(h - 1);
            for (a, &p) in acc.iter_mut().zip(&tmp[yy * row..(yy + 1) * row]) {
                *a += kj * p as u32;
            }
        }
        for (o, a) in out[y * row..(y + 1) * row].iter_mut().zip(&acc) {
            *o = (a >> 16).min(255) as u8;
        }
    }
}

/// A solid seen by a depth camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// A sphere.
    Sphere {
        /// Centre (m).
        center_m: Vector3<f64>,
        /// Radius (m).
        radius_m: f64,
    },
    /// An oriented box.
    Box {
        /// Centre (m).
        center_m: Vector3<f64>,
        /// Half extents (m).
        half_extents_m: Vector3<f64>,
        /// Orientation.
        rotation: Rotation3<f64>,
    },
    /// A capsule.
    Capsule(Capsule),
}

/// What a depth camera sees.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthScene {
    /// The obstacles.
    pub solids: Vec<Solid>,
    /// The robot's links.
    pub robot: Vec<Capsule>,
    /// A floor plane at this height, if any (m).
    pub floor_z_m: Option<f64>,
    /// Range noise at 1 m (mm, standard deviation; grows with the square of the range).
    /// Default 1.5.
    pub noise_mm_at_1m: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// What a depth pixel saw.
pub mod label {
    /// Nothing (no reading).
    pub const NONE: u16 = 0;
    /// The floor.
    pub const FLOOR: u16 = 1;
    /// The robot.
    pub const ROBOT: u16 = 2;
    /// Solid `i` is `SOLID + i`.
    pub const SOLID: u16 = 3;
}

impl Solid {
    fn hit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        match self {
            Solid::Sphere { center_m, radius_m } => hit_sphere(o, d, center_m, *radius_m),
            Solid::Box { center_m, half_extents_m, rotation } => hit_box(o, d, center_m, half_extents_m, rotation),
            Solid::Capsule(c) => hit_capsule(o, d, c),
        }
    }

    fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Solid::Sphere { center_m, radius_m } => {
                (center_m - Vector3::repeat(*radius_m), center_m + Vector3::repeat(*radius_m))
            }
            Solid::Box { center_m, half_extents_m, .. } => {
                let r = Vector3::repeat(half_extents_m.norm());
                (center_m - r, center_m + r)
            }
            Solid::Capsule(c) => c.bounds(0.0),
        }
    }
}

/// Render the depth scene: the frame and the label of every pixel ([`label`]). Each solid
/// and link is ray cast only within its projected box, into a depth buffer.
pub fn render_depth(camera: &Camera, scene: &DepthScene) -> (DepthFrame, Vec<u16>) {
    let k = camera.intrinsics;
    let (w, h) = (k.width_px, k.height_px);
    let n = (w * h) as usize;
    let axis = camera.pose.rotation * Vector3::z();
    let mut t_best = vec![f64::INFINITY; n];
    let mut labels = vec![label::NONE; n];
    let rays: Vec<Vector3<f64>> =
        (0..n).map(|i| camera.ray((i as u32 % w) as f64 + 0.5, (i as u32 / w) as f64 + 0.5).1).collect();
    let o = camera.pose.position_m;
    if let Some(f) = scene.floor_z_m {
        for i in 0..n {
            if let Some(t) = hit_plane(&o, &rays[i], f) {
                t_best[i] = t;
                labels[i] = label::FLOOR;
            }
        }
    }
    let items = scene
        .solids
        .iter()
        .enumerate()
        .map(|(i, s)| (*s, label::SOLID + i as u16))
        .chain(scene.robot.iter().map(|c| (Solid::Capsule(*c), label::ROBOT)));
    for (solid, l) in items {
        let (lo, hi) = solid.bounds();
        let Some([u0, v0, u1, v1]) = pixel_box(camera, &lo, &hi) else { continue };
        for v in v0..=v1 {
            for u in u0..=u1 {
                let i = (v * w + u) as usize;
                if let Some(t) = solid.hit(&o, &rays[i])
                    && t < t_best[i]
                {
                    t_best[i] = t;
                    labels[i] = l;
                }
            }
        }
    }
    let mut rng = SplitMix64::new(scene.seed);
    let mm = (0..n)
        .map(|i| {
            if !t_best[i].is_finite() {
                return 0;
            }
            let z = t_best[i] * rays[i].dot(&axis);
            let noisy = z * 1e3 + scene.noise_mm_at_1m * z * z * rng.normal();
            noisy.round().clamp(1.0, 65535.0) as u16
        })
        .collect();
    (DepthFrame { width_px: w, height_px: h, mm }, labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_hit_matches_the_sphere_when_degenerate_and_the_side_otherwise() {
        let o = Vector3::new(0.0, 0.0, 2.0);
        let d = -Vector3::z();
        let c = Capsule { a_m: Vector3::new(-0.5, 0.0, 0.0), b_m: Vector3::new(0.5, 0.0, 0.0), radius_m: 0.1 };
        assert!((hit_capsule(&o, &d, &c).expect("side") - 1.9).abs() < 1e-12);
        let end = Capsule { a_m: Vector3::zeros(), b_m: Vector3::zeros(), radius_m: 0.2 };
        assert!((hit_capsule(&o, &d, &end).expect("sphere") - 1.8).abs() < 1e-12);
        let miss = Capsule { a_m: Vector3::new(1.0, 1.0, 0.0), b_m: Vector3::new(2.0, 1.0, 0.0), radius_m: 0.1 };
        assert!(hit_capsule(&o, &d, &miss).is_none());
    }

    #[test]
    fn culling_by_projected_boxes_changes_no_pixel() {
        use crate::camera::{CameraPose, Intrinsics};
        let pose =
            CameraPose::look_at(Vector3::new(1.8, 0.3, 1.3), Vector3::new(0.3, 0.0, 0.45), Vector3::z()).expect("pose");
        let cam = Camera { intrinsics: Intrinsics::KINECT_V1, pose };
        let arm = [
            Capsule { a_m: Vector3::new(0.0, 0.0, 0.0), b_m: Vector3::new(0.0, 0.0, 0.31), radius_m: 0.09 },
            Capsule { a_m: Vector3::new(0.0, 0.0, 0.31), b_m: Vector3::new(0.35, 0.1, 0.8), radius_m: 0.07 },
            Capsule { a_m: Vector3::new(0.35, 0.1, 0.8), b_m: Vector3::new(0.62, 0.0, 0.6), radius_m: 0.05 },
        ];
        let solids = vec![
            Solid::Sphere { center_m: Vector3::new(0.5, 0.45, 0.5), radius_m: 0.1 },
            Solid::Box {
                center_m: Vector3::new(0.45, -0.3, 0.35),
                half_extents_m: Vector3::new(0.06, 0.08, 0.1),
                rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3),
            },
        ];
        let scene = DepthScene {
            solids: solids.clone(),
            robot: arm.to_vec(),
            floor_z_m: Some(0.0),
            noise_mm_at_1m: 0.0,
            seed: 1,
        };
        let (_, labels) = render_depth(&cam, &scene);
        let k = cam.intrinsics;
        let mut differ = 0;
        for v in 0..k.height_px {
            for u in 0..k.width_px {
                let (o, d) = cam.ray(u as f64 + 0.5, v as f64 + 0.5);
                let mut best = (hit_plane(&o, &d, 0.0).unwrap_or(f64::INFINITY), label::FLOOR);
                if !best.0.is_finite() {
                    best.1 = label::NONE;
                }
                for (i, s) in solids.iter().enumerate() {
                    if let Some(t) = s.hit(&o, &d).filter(|&t| t < best.0) {
                        best = (t, label::SOLID + i as u16);
                    }
                }
                for c in &arm {
                    if let Some(t) = hit_capsule(&o, &d, c).filter(|&t| t < best.0) {
                        best = (t, label::ROBOT);
                    }
                }
                differ += usize::from(labels[(v * k.width_px + u) as usize] != best.1);
            }
        }
        assert_eq!(differ, 0, "{differ} pixels differ from brute-force ray casting");
    }

    #[test]
    fn box_hit_from_outside_and_inside() {
        let o = Vector3::new(0.0, 0.0, 2.0);
        let r = Rotation3::identity();
        let t = hit_box(&o, &-Vector3::z(), &Vector3::zeros(), &Vector3::new(0.2, 0.2, 0.3), &r).expect("hit");
        assert!((t - 1.7).abs() < 1e-12);
        let inside =
            hit_box(&Vector3::zeros(), &Vector3::x(), &Vector3::zeros(), &Vector3::repeat(0.5), &r).expect("exit");
        assert!((inside - 0.5).abs() < 1e-12);
    }
}
