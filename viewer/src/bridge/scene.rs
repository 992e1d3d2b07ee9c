//! The 3D scene under `world/`, drawn at most at `scene_rate_hz` of simulated time: each
//! arm (capsules, joint frames, end effector and trail, target and path, critical points,
//! virtual forces, bumpers), the obstacles coloured by the nearest arm's distance, the
//! human skeletons (`protocol::BodyJoint::BONES`) and the contact and sensor forces.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Rotation3, Vector3};
use protocol::{Avoided, BodyJoint, Contacts, ControllerStatus, Method, ShapeMsg, SkeletonJoint};
use rerun::{Arrows3D, Boxes3D, Capsules3D, Color, Ellipsoids3D, LineStrips3D, Points3D};

use super::batch::Frames;
use super::palette::{ARM_COLORS, GREY, ORANGE, RED, YELLOW, a3, activation_color, rgb, v3};
use super::{ArmTrack, Bridge, Thresholds};
use crate::{ViewerError, layout};

/// Where a scene frame goes: the batch's frames, at the frame's stamp.
struct Out<'a> {
    frames: &'a mut Frames,
    stamp_ns: u64,
}

impl Out<'_> {
    fn log(&mut self, path: impl AsRef<str>, archetype: &impl rerun::AsComponents) -> Result<(), ViewerError> {
        self.frames.log(path.as_ref(), self.stamp_ns, archetype);
        Ok(())
    }
}

impl Bridge {
    fn arrow(&self, f: &Vector3<f64>) -> [f32; 3] {
        let len = f.norm() * self.params.force_scale_m_per_n;
        if len <= self.params.max_arrow_m || len == 0.0 {
            v3(&(f * self.params.force_scale_m_per_n))
        } else {
            v3(&(f * (self.params.max_arrow_m / f.norm())))
        }
    }

    /// The nearest any arm came to obstacle `id` in the latest statuses, with that arm's
    /// thresholds.
    fn obstacle_color(&self, id: u32) -> Color {
        let mut best: Option<(f64, Thresholds)> = None;
        for a in &self.arms {
            if let Some(s) = &a.status {
                for c in s.critical.iter().filter(|c| c.avoided == Avoided::Obstacle { id }) {
                    if best.is_none_or(|(d, _)| c.distance_m < d) {
                        best = Some((c.distance_m, a.thresholds));
                    }
                }
            }
        }
        match best {
            Some((d, t)) if d < t.d_b_m => RED,
            Some((d, t)) if d < t.d_m_m => ORANGE,
            Some((d, t)) if d < t.d_i_m => YELLOW,
            _ => GREY,
        }
    }

    pub(super) fn scene(&mut self, stamp_ns: u64) -> Result<(), ViewerError> {
        self.scenes += 1;
        // The arms' poses at their newest states, and one more point of each trail.
        let trail = self.params.trail_points.max(1);
        for a in self.arms.iter_mut() {
            let Some(st) = &a.state else { continue };
            a.model.forward_kinematics(&mut a.data, &st.q_rad);
            a.geometry.update(&a.data);
            a.ee_trail.push_back(v3(&a.data.ee_pose.p));
            while a.ee_trail.len() > trail {
                a.ee_trail.pop_front();
            }
            if let Some(t) = a.target_m {
                a.target_path.push_back(a3(&t));
                while a.target_path.len() > trail {
                    a.target_path.pop_front();
                }
            }
        }
        let mut frames = std::mem::take(&mut self.frames);
        let before = frames.rows();
        let r = self.draw(&mut Out { frames: &mut frames, stamp_ns });
        for _ in before..frames.rows() {
            self.batch.touch(stamp_ns);
        }
        self.frames = frames;
        r
    }

    fn draw(&self, out: &mut Out<'_>) -> Result<(), ViewerError> {
        for (i, a) in self.arms.iter().enumerate() {
            if a.state.is_some() {
                self.arm_scene(out, i, a)?;
            }
        }
        self.obstacle_scene(out)?;
        self.human_scene(out)?;
        self.contact_scene(out)
    }

    fn arm_scene(&self, out: &mut Out<'_>, i: usize, a: &ArmTrack) -> Result<(), ViewerError> {
        let base = ARM_COLORS[i % ARM_COLORS.len()];
        // Links, tinted by the activation of their critical points.
        let caps = a.geometry.capsules();
        let mut link_act: BTreeMap<usize, f64> = BTreeMap::new();
        if let Some(s) = &a.status {
            for c in &s.critical {
                let e = link_act.entry(c.link as usize).or_insert(0.0);
                *e = e.max(c.activation);
            }
        }
        let colors: Vec<Color> = caps
            .iter()
            .map(|c| match link_act.get(&c.0) {
                Some(&act) if act > 0.0 => activation_color(act),
                _ => base,
            })
            .collect();
        out.log(
            a.paths.links.as_str(),
            &Capsules3D::from_endpoints_and_radii(
                caps.iter().map(|c| v3(&c.1)),
                caps.iter().map(|c| v3(&c.2)),
                caps.iter().map(|c| c.3 as f32),
            )
            .with_colors(colors),
        )?;
        // Joint frames as axis triads (x red, y green, z blue).
        let l = self.params.frame_axis_m;
        let mut origins = Vec::new();
        let mut vectors = Vec::new();
        let mut frame_colors = Vec::new();
        for pose in a.data.link_pose.iter().take(a.model.dof()) {
            for (k, c) in [RED, rgb(40, 200, 40), rgb(40, 80, 230)].into_iter().enumerate() {
                origins.push(v3(&pose.p));
                vectors.push(v3(&(pose.r.column(k).into_owned() * l)));
                frame_colors.push(c);
            }
        }
        out.log(
            a.paths.joints.as_str(),
            &Arrows3D::from_vectors(vectors).with_origins(origins).with_colors(frame_colors),
        )?;
        out.log(a.paths.ee.as_str(), &Points3D::new([v3(&a.data.ee_pose.p)]).with_radii([0.012]).with_colors([base]))?;
        if a.ee_trail.len() >= 2 {
            out.log(
                a.paths.ee_trail.as_str(),
                &LineStrips3D::new([a.ee_trail.iter().copied().collect::<Vec<_>>()]).with_colors([base]),
            )?;
        }
        if let Some(t) = &a.target_m {
            out.log(a.paths.target.as_str(), &Points3D::new([a3(t)]).with_radii([0.01]).with_colors([RED]))?;
        }
        if a.target_path.len() >= 2 {
            out.log(
                a.paths.target_path.as_str(),
                &LineStrips3D::new([a.target_path.iter().copied().collect::<Vec<_>>()]).with_colors([rgb(230, 90, 90)]),
            )?;
        }
        // Critical points: distance vectors and virtual forces, coloured by activation (none
        // before the first status).
        let none = ControllerStatus {
            version: protocol::SCHEMA_VERSION,
            seq: 0,
            stamp_ns: 0,
            method: Method::default(),
            params_rev: 0,
            critical: Vec::new(),
            min_distance_m: f64::MAX,
            tracking_error: 0.0,
            aborted: false,
            stale_perception: false,
            compute_time_ns: 0,
            dropped: Vec::new(),
            obstacles: 0,
            obstacles_stamp_ns: 0,
            solver_failures: 0,
        };
        {
            let s = a.status.as_ref().unwrap_or(&none);
            let from: Vec<[f32; 3]> = s.critical.iter().map(|c| a3(&c.point_robot_m)).collect();
            let d: Vec<[f32; 3]> = s
                .critical
                .iter()
                .map(|c| {
                    let v = Vector3::from(c.point_other_m) - Vector3::from(c.point_robot_m);
                    v3(&v)
                })
                .collect();
            let cols: Vec<Color> = s.critical.iter().map(|c| activation_color(c.activation)).collect();
            out.log(a.paths.critical.as_str(), &Arrows3D::from_vectors(d).with_origins(from).with_colors(cols))?;
            let forced: Vec<_> = s.critical.iter().filter(|c| Vector3::from(c.virtual_force_n).norm() > 0.0).collect();
            out.log(
                a.paths.virtual_forces.as_str(),
                &Arrows3D::from_vectors(forced.iter().map(|c| self.arrow(&Vector3::from(c.virtual_force_n))))
                    .with_origins(forced.iter().map(|c| a3(&c.point_robot_m)))
                    .with_colors(forced.iter().map(|c| activation_color(c.activation)))
                    .with_labels(forced.iter().map(|c| format!("{:.0} N", Vector3::from(c.virtual_force_n).norm()))),
            )?;
        }
        // Bumpers: a pad on each side of every link, lit when switched.
        if let Some(st) = &a.state
            && !st.bumpers.is_empty()
        {
            let mut pads = Vec::new();
            let mut cols = Vec::new();
            for (link, sides) in st.bumpers.iter().enumerate() {
                let Some(cap) = caps.iter().find(|c| c.0 == link) else { continue };
                let mid = 0.5 * (cap.1 + cap.2);
                let left = Vector3::z().cross(&(cap.2 - cap.1));
                let left = if left.norm() > 1e-9 { left.normalize() } else { Vector3::x() };
                for (side, sign) in [(0usize, 1.0), (1, -1.0)] {
                    pads.push(v3(&(mid + left * (sign * cap.3))));
                    cols.push(if sides[side] { rgb(255, 230, 0) } else { rgb(70, 70, 70) });
                }
            }
            out.log(a.paths.bumpers.as_str(), &Points3D::new(pads).with_radii([0.01]).with_colors(cols))?;
        }
        Ok(())
    }

    fn obstacle_scene(&self, out: &mut Out<'_>) -> Result<(), ViewerError> {
        let Some(set) = &self.obstacles else { return Ok(()) };
        let (mut sph_c, mut sph_r, mut sph_col) = (Vec::new(), Vec::new(), Vec::new());
        let (mut cap_a, mut cap_b, mut cap_r, mut cap_col) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut box_c, mut box_h, mut box_q, mut box_col) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut hull_p, mut hull_col) = (Vec::new(), Vec::new());
        for o in &set.obstacles {
            let color = self.obstacle_color(o.id);
            let p = Vector3::from(o.position_m);
            let q = protocol::orientation::unit_quaternion(&o.orientation_xyzw);
            let r: Matrix3<f64> = *Rotation3::from(q).matrix();
            match &o.shape {
                ShapeMsg::Sphere { radius_m } => {
                    sph_c.push(v3(&p));
                    sph_r.push([*radius_m as f32; 3]);
                    sph_col.push(color);
                }
                ShapeMsg::Capsule { half_length_m, radius_m } => {
                    let axis = r.column(2) * *half_length_m;
                    cap_a.push(v3(&(p - axis)));
                    cap_b.push(v3(&(p + axis)));
                    cap_r.push(*radius_m as f32);
                    cap_col.push(color);
                }
                ShapeMsg::Box { half_extents_m } => {
                    box_c.push(v3(&p));
                    box_h.push(a3(half_extents_m));
                    let qc = q.coords;
                    box_q.push(rerun::Quaternion::from_xyzw([qc.x as f32, qc.y as f32, qc.z as f32, qc.w as f32]));
                    box_col.push(color);
                }
                ShapeMsg::Hull { points_m } => {
                    for v in points_m {
                        hull_p.push(v3(&(p + r * Vector3::from(*v))));
                        hull_col.push(color);
                    }
                }
            }
        }
        out.log(
            layout::obstacles("spheres"),
            &Ellipsoids3D::from_centers_and_half_sizes(sph_c, sph_r)
                .with_colors(sph_col)
                .with_fill_mode(rerun::FillMode::Solid),
        )?;
        out.log(
            layout::obstacles("capsules"),
            &Capsules3D::from_endpoints_and_radii(cap_a, cap_b, cap_r).with_colors(cap_col),
        )?;
        out.log(
            layout::obstacles("boxes"),
            &Boxes3D::from_centers_and_half_sizes(box_c, box_h)
                .with_quaternions(box_q)
                .with_colors(box_col)
                .with_fill_mode(rerun::FillMode::Solid),
        )?;
        out.log(layout::obstacles("hulls"), &Points3D::new(hull_p).with_radii([0.006]).with_colors(hull_col))?;
        Ok(())
    }

    fn human_scene(&self, out: &mut Out<'_>) -> Result<(), ViewerError> {
        if self.humans.is_empty() {
            return Ok(());
        }
        let joints: Vec<&SkeletonJoint> = self.humans.values().flat_map(|h| h.joints.iter()).collect();
        out.log(
            layout::human("joints"),
            &Points3D::new(joints.iter().map(|j| a3(&j.position_m))).with_radii([0.02]).with_colors(joints.iter().map(
                |j| {
                    let c = (j.confidence.clamp(0.0, 1.0) * 200.0) as u8 + 55;
                    rgb(c, c / 2, 40)
                },
            )),
        )?;
        let mut bones: Vec<Vec<[f32; 3]>> = Vec::new();
        for h in self.humans.values() {
            for (a, b) in BodyJoint::BONES {
                if let (Some(a), Some(b)) = (h.joint(a), h.joint(b)) {
                    bones.push(vec![a3(&a.position_m), a3(&b.position_m)]);
                }
            }
        }
        out.log(layout::human("bones"), &LineStrips3D::new(bones).with_colors([rgb(230, 150, 60)]).with_radii([0.01]))?;
        Ok(())
    }

    fn contact_scene(&self, out: &mut Out<'_>) -> Result<(), ViewerError> {
        let none =
            Contacts { version: protocol::SCHEMA_VERSION, stamp_ns: 0, contacts: vec![], sensor_force_n: [0.0; 3] };
        let c = self.contacts.as_ref().unwrap_or(&none);
        out.log(
            layout::contacts(),
            &Arrows3D::from_vectors(c.contacts.iter().map(|k| self.arrow(&Vector3::from(k.force_n))))
                .with_origins(c.contacts.iter().map(|k| a3(&k.point_m)))
                .with_colors([RED])
                .with_labels(c.contacts.iter().map(|k| format!("{:.1} N", Vector3::from(k.force_n).norm()))),
        )?;
        // The sensor reading at the sensor obstacle(s).
        let at: Vec<[f32; 3]> = self
            .obstacles
            .iter()
            .flat_map(|s| s.obstacles.iter())
            .filter(|o| self.sensor_obstacles.contains(&o.id))
            .map(|o| a3(&o.position_m))
            .collect();
        if let Some(p) = at.first() {
            let f = Vector3::from(c.sensor_force_n);
            out.log(
                layout::sensor(),
                &Arrows3D::from_vectors([self.arrow(&f)])
                    .with_origins([*p])
                    .with_colors([rgb(255, 0, 255)])
                    .with_labels([format!("sensor {:.1} N", f.norm())]),
            )?;
        }
        Ok(())
    }
}
