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

use image::{Rgb, RgbImage};
use nalgebra::{Rotation3, Vector3};

use crate::camera::{Camera, Capsule};
use crate::frame::DepthFrame;
use crate::rng::Rng;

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

/// Render the table scene.
pub fn render_table(camera: &Camera, scene: &TableScene) -> RgbImage {
    let k = camera.intrinsics;
    let (w, h) = (k.width_px, k.height_px);
    let e = scene.effects;
    let mut acc = vec![[0.0f64; 3]; (w * h) as usize];
    const SUB: [f64; 2] = [0.25, 0.75];
    for v in 0..h {
        for u in 0..w {
            let mut sum = [0.0; 3];
            for sv in SUB {
                for su in SUB {
                    let (o, d) = camera.ray(u as f64 + su, v as f64 + sv);
                    let t_occ =
                        scene.occluders.iter().filter_map(|c| hit_capsule(&o, &d, c)).fold(f64::INFINITY, f64::min);
                    let t_tab = hit_plane(&o, &d, scene.table_z_m).unwrap_or(f64::INFINITY);
                    let rgb = if t_occ < t_tab {
                        [92, 94, 100]
                    } else if t_tab.is_finite() {
                        let p = o + d * t_tab;
                        scene
                            .discs
                            .iter()
                            .rev()
                            .find(|dc| {
                                (p.x - dc.center_m[0]).powi(2) + (p.y - dc.center_m[1]).powi(2)
                                    <= dc.radius_m * dc.radius_m
                            })
                            .map_or(scene.table_rgb, |dc| dc.rgb)
                    } else {
                        [40, 40, 40]
                    };
                    for c in 0..3 {
                        sum[c] += rgb[c] as f64 / 4.0;
                    }
                }
            }
            let light = 1.0 - e.lighting_falloff * (u as f64 / w as f64 + v as f64 / h as f64) / 2.0;
            acc[(v * w + u) as usize] = sum.map(|x| x * light);
        }
    }
    let mut rng = Rng::new(e.seed);
    let mut img = RgbImage::new(w, h);
    for (i, px) in img.pixels_mut().enumerate() {
        let a = acc[i];
        *px = Rgb([0, 1, 2].map(|c| (a[c] + e.noise_sigma * rng.normal()).round().clamp(0.0, 255.0) as u8));
    }
    if e.blur_sigma_px > 0.0 {
        img = imageproc::filter::gaussian_blur_f32(&img, e.blur_sigma_px as f32);
    }
    img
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

/// Render the depth scene: the frame and the label of every pixel ([`label`]).
pub fn render_depth(camera: &Camera, scene: &DepthScene) -> (DepthFrame, Vec<u16>) {
    let k = camera.intrinsics;
    let (w, h) = (k.width_px, k.height_px);
    let axis = camera.pose.rotation * Vector3::z();
    let mut rng = Rng::new(scene.seed);
    let mut mm = vec![0u16; (w * h) as usize];
    let mut labels = vec![label::NONE; (w * h) as usize];
    for v in 0..h {
        for u in 0..w {
            let (o, d) = camera.ray(u as f64 + 0.5, v as f64 + 0.5);
            let mut best = (f64::INFINITY, label::NONE);
            let mut take = |t: Option<f64>, l: u16| {
                if let Some(t) = t
                    && t < best.0
                {
                    best = (t, l);
                }
            };
            for (i, s) in scene.solids.iter().enumerate() {
                let t = match s {
                    Solid::Sphere { center_m, radius_m } => hit_sphere(&o, &d, center_m, *radius_m),
                    Solid::Box { center_m, half_extents_m, rotation } => {
                        hit_box(&o, &d, center_m, half_extents_m, rotation)
                    }
                    Solid::Capsule(c) => hit_capsule(&o, &d, c),
                };
                take(t, label::SOLID + i as u16);
            }
            for c in &scene.robot {
                take(hit_capsule(&o, &d, c), label::ROBOT);
            }
            if let Some(f) = scene.floor_z_m {
                take(hit_plane(&o, &d, f), label::FLOOR);
            }
            if best.0.is_finite() {
                let z = best.0 * d.dot(&axis);
                let noisy = z * 1e3 + scene.noise_mm_at_1m * z * z * rng.normal();
                let i = (v * w + u) as usize;
                mm[i] = noisy.round().clamp(1.0, 65535.0) as u16;
                labels[i] = best.1;
            }
        }
    }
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
