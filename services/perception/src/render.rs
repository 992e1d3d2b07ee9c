//! The simulated camera of a scenario's `[camera]`: the frame it takes of the scripted
//! obstacles and the arms ([`vision::render`]) — a table camera's colour discs with the
//! arms occluding them, a depth camera's solids, the robot and the floor — with the
//! scenario's noise, blur and lighting, seeded per frame (the render seed plus the frame's
//! index), so a run is repeatable.

use nalgebra::{Rotation3, Vector3};
use protocol::{ObstacleMsg, ShapeMsg};
use scenario::camera::{CameraKind, CameraSpec};
use vision::Capsule;
use vision::render::{DepthScene, Disc, Solid, TableScene, render_depth, render_table};

use crate::frame_source::{FrameSource, Polled, Sight};
use crate::frames::Frame;
use protocol::ns_of_s;

/// The RGB of a class's hue range, fully saturated and fairly bright.
fn class_rgb(c: &vision::ColorClass) -> [u8; 3] {
    let [h0, h1] = c.hue_deg;
    let h = if h0 <= h1 { (h0 + h1) / 2.0 } else { ((h0 + h1 + 360.0) / 2.0) % 360.0 };
    let (s, v) = (0.85, 0.85);
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|u| ((u + m) * 255.0).round() as u8)
}

fn rotation(q: &[f64; 4]) -> Rotation3<f64> {
    protocol::orientation::unit_quaternion(q).to_rotation_matrix()
}

/// A scenario's simulated camera.
#[derive(Debug, Clone)]
pub struct Renderer {
    spec: CameraSpec,
    /// The colour each obstacle is painted in (the table classes' in turn).
    class_rgb: Vec<[u8; 3]>,
}

impl Renderer {
    /// The simulated camera of `spec`.
    pub fn of(spec: &CameraSpec) -> Self {
        Self { spec: spec.clone(), class_rgb: spec.table.classes.iter().map(class_rgb).collect() }
    }

    /// The frame number `index` of `truth` (the scripted obstacles), the `robot`'s capsules
    /// in the way.
    pub fn render(&self, truth: &[ObstacleMsg], robot: &[Capsule], index: u64) -> Frame {
        let r = &self.spec.render;
        let seed = r.seed.wrapping_add(index);
        match self.spec.kind {
            CameraKind::Table => {
                let mut scene = TableScene::new(self.spec.table_z_m);
                scene.effects = vision::Effects {
                    noise_sigma: r.noise_sigma,
                    blur_sigma_px: r.blur_sigma_px,
                    lighting_falloff: r.lighting_falloff,
                    seed,
                };
                for (i, o) in truth.iter().enumerate() {
                    let radius_m = match &o.shape {
                        ShapeMsg::Sphere { radius_m } | ShapeMsg::Capsule { radius_m, .. } => *radius_m,
                        ShapeMsg::Box { half_extents_m } => half_extents_m[0].max(half_extents_m[1]),
                        ShapeMsg::Hull { points_m } => points_m.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max),
                    };
                    let rgb = self.class_rgb.get(i % self.class_rgb.len().max(1)).copied().unwrap_or([200, 30, 30]);
                    scene.discs.push(Disc { center_m: [o.position_m[0], o.position_m[1]], radius_m, rgb });
                }
                scene.occluders = robot.to_vec();
                Frame::Color(render_table(&self.spec.camera, &scene))
            }
            CameraKind::Depth => {
                let solids = truth.iter().map(solid).collect();
                let scene = DepthScene {
                    solids,
                    robot: robot.to_vec(),
                    floor_z_m: r.floor_z_m,
                    noise_mm_at_1m: r.noise_mm_at_1m,
                    seed,
                };
                Frame::Depth(render_depth(&self.spec.camera, &scene).0)
            }
        }
    }
}

/// A frame when one is due, of the scene at that time.
impl FrameSource for Renderer {
    fn poll(&mut self, s: &Sight<'_>) -> Polled {
        let frame = s.due.then(|| (self.render(s.truth, s.robot, s.index), ns_of_s(s.t_s)));
        Polled { frame, ..Polled::default() }
    }
}

/// The solid a depth camera sees of an obstacle (a hull as its bounding box).
fn solid(o: &ObstacleMsg) -> Solid {
    let c = Vector3::from(o.position_m);
    let r = rotation(&o.orientation_xyzw);
    match &o.shape {
        ShapeMsg::Sphere { radius_m } => Solid::Sphere { center_m: c, radius_m: *radius_m },
        ShapeMsg::Capsule { half_length_m, radius_m } => {
            let axis = r * Vector3::z() * *half_length_m;
            Solid::Capsule(Capsule { a_m: c - axis, b_m: c + axis, radius_m: *radius_m })
        }
        ShapeMsg::Box { half_extents_m } => {
            Solid::Box { center_m: c, half_extents_m: (*half_extents_m).into(), rotation: r }
        }
        ShapeMsg::Hull { points_m } => {
            let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
            for p in points_m {
                lo = lo.inf(&Vector3::from(*p));
                hi = hi.sup(&Vector3::from(*p));
            }
            Solid::Box { center_m: c + r * ((lo + hi) / 2.0), half_extents_m: (hi - lo) / 2.0, rotation: r }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_colours_fall_in_their_classes() {
        for c in vision::ColorClass::defaults() {
            let (h, s, v) = vision::color::hsv(class_rgb(&c));
            assert!(c.contains(h, s, v), "{} → {:?}", c.name, class_rgb(&c));
        }
    }
}
