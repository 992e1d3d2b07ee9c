//! The pinhole camera: intrinsics (focal lengths and principal point in pixels, no lens
//! distortion — undistort first if the lens has any) and the camera's pose in the robot
//! frame. Camera frame as OpenCV's: x right, y down, z forward (the optical axis).
//!
//! A point `p_c` in the camera frame projects to `u = fx·x/z + cx`, `v = fy·y/z + cy`;
//! a pixel at depth `z` deprojects to `p_c = ((u − cx)·z/fx, (v − cy)·z/fy, z)`; and
//! `p_robot = R·p_c + t` with the pose's rotation `R` and position `t`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics of a `width_px × height_px` image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Focal length along u (px).
    pub fx_px: f64,
    /// Focal length along v (px).
    pub fy_px: f64,
    /// Principal point u (px).
    pub cx_px: f64,
    /// Principal point v (px).
    pub cy_px: f64,
}

impl Intrinsics {
    /// The Kinect v1 depth camera as libfreenect's registration reports it (640 × 480,
    /// f ≈ 580 px): a sane default until the device's own calibration is given.
    pub const KINECT_V1: Self =
        Self { width_px: 640, height_px: 480, fx_px: 580.0, fy_px: 580.0, cx_px: 319.5, cy_px: 239.5 };

    /// A 640 × 480 webcam with a 60° horizontal field of view (f ≈ 554 px).
    pub const WEBCAM_VGA: Self =
        Self { width_px: 640, height_px: 480, fx_px: 554.256, fy_px: 554.256, cx_px: 320.0, cy_px: 240.0 };

    /// Check positive, finite values; the message names the offending one.
    pub fn validate(&self) -> Result<(), String> {
        if self.width_px == 0 || self.height_px == 0 {
            return Err(format!("image size {} × {} px must not be empty", self.width_px, self.height_px));
        }
        for (name, v) in [("fx_px", self.fx_px), ("fy_px", self.fy_px)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be positive and finite"));
            }
        }
        for (name, v) in [("cx_px", self.cx_px), ("cy_px", self.cy_px)] {
            if !v.is_finite() {
                return Err(format!("{name} = {v} must be finite"));
            }
        }
        Ok(())
    }
}

/// Where the camera is: its optical centre and orientation in the robot frame. In files,
/// either `position_m` + `look_at_m` (+ `up`, default +z) or `position_m` +
/// `orientation_xyzw` (camera frame → robot frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PoseSpec", into = "PoseSpec")]
pub struct CameraPose {
    /// Optical centre (m, robot frame).
    pub position_m: Vector3<f64>,
    /// Rotation from the camera frame to the robot frame.
    pub rotation: Rotation3<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseSpec {
    position_m: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    look_at_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    up: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    orientation_xyzw: Option<[f64; 4]>,
}

impl TryFrom<PoseSpec> for CameraPose {
    type Error = String;
    fn try_from(s: PoseSpec) -> Result<Self, String> {
        let p = Vector3::from(s.position_m);
        if !p.iter().all(|x| x.is_finite()) {
            return Err(format!("camera position_m {:?} must be finite", s.position_m));
        }
        match (s.look_at_m, s.orientation_xyzw) {
            (Some(t), None) => CameraPose::look_at(p, t.into(), s.up.unwrap_or([0.0, 0.0, 1.0]).into()),
            (None, Some([x, y, z, w])) => {
                let n = nalgebra::Quaternion::new(w, x, y, z).norm();
                if !(n.is_finite() && n > 1e-9) {
                    return Err(format!("camera orientation_xyzw {:?} is not a rotation", [x, y, z, w]));
                }
                let rotation = protocol::orientation::unit_quaternion(&[x, y, z, w]).to_rotation_matrix();
                Ok(CameraPose { position_m: p, rotation })
            }
            _ => Err("a camera pose needs exactly one of look_at_m and orientation_xyzw".into()),
        }
    }
}

impl From<CameraPose> for PoseSpec {
    fn from(c: CameraPose) -> Self {
        let q = UnitQuaternion::from_rotation_matrix(&c.rotation);
        PoseSpec {
            position_m: c.position_m.into(),
            look_at_m: None,
            up: None,
            orientation_xyzw: Some(protocol::orientation::xyzw(&q)),
        }
    }
}

impl CameraPose {
    /// A camera at `eye` looking at `target`, image "up" towards `up` (robot frame).
    pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>, up: Vector3<f64>) -> Result<Self, String> {
        let z = target - eye;
        if !(z.iter().all(|x| x.is_finite()) && z.norm() > 1e-9) {
            return Err(format!("camera look_at_m {target:?} must differ from position_m {eye:?}"));
        }
        let z = z.normalize();
        let x = z.cross(&up);
        if x.norm() < 1e-9 {
            return Err(format!("camera up {up:?} is parallel to the viewing direction"));
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let m = Matrix3::from_columns(&[x, y, z]);
        Ok(Self { position_m: eye, rotation: Rotation3::from_matrix_unchecked(m) })
    }

    /// A robot-frame point in the camera frame.
    pub fn to_camera(&self, p_m: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p_m - self.position_m))
    }

    /// A camera-frame point in the robot frame.
    pub fn to_robot(&self, p_c: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_c + self.position_m
    }
}

/// A camera: intrinsics and pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose in the robot frame.
    pub pose: CameraPose,
}

impl Camera {
    /// The pixel (u, v) of a robot-frame point, `None` behind the camera.
    pub fn project(&self, p_m: &Vector3<f64>) -> Option<[f64; 2]> {
        let c = self.pose.to_camera(p_m);
        if c.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        Some([k.fx_px * c.x / c.z + k.cx_px, k.fy_px * c.y / c.z + k.cy_px])
    }

    /// The ray through pixel coordinates (u, v): origin and unit direction, robot frame.
    pub fn ray(&self, u_px: f64, v_px: f64) -> (Vector3<f64>, Vector3<f64>) {
        let k = &self.intrinsics;
        let d = Vector3::new((u_px - k.cx_px) / k.fx_px, (v_px - k.cy_px) / k.fy_px, 1.0);
        (self.pose.position_m, (self.pose.rotation * d).normalize())
    }
}

/// A capsule (the robot's links): the segment `a_m`–`b_m` swept by `radius_m`, robot frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the core segment (m).
    pub a_m: Vector3<f64>,
    /// The other end (m).
    pub b_m: Vector3<f64>,
    /// Radius (m).
    pub radius_m: f64,
}

impl Capsule {
    /// Distance from `p` to the core segment (m).
    pub fn segment_distance(&self, p: &Vector3<f64>) -> f64 {
        let ab = self.b_m - self.a_m;
        let l2 = ab.norm_squared();
        let s = if l2 > 0.0 { ((p - self.a_m).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a_m + ab * s)).norm()
    }

    /// Axis-aligned bounds inflated by `margin_m`: (min, max).
    pub fn bounds(&self, margin_m: f64) -> (Vector3<f64>, Vector3<f64>) {
        let r = Vector3::repeat(self.radius_m + margin_m);
        (self.a_m.inf(&self.b_m) - r, self.a_m.sup(&self.b_m) + r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        let pose = CameraPose::look_at(Vector3::new(0.3, -0.2, 1.2), Vector3::new(0.35, -0.25, 0.0), Vector3::x())
            .expect("pose");
        Camera { intrinsics: Intrinsics::WEBCAM_VGA, pose }
    }

    #[test]
    fn project_inverts_the_ray() {
        let c = cam();
        for p in [Vector3::new(0.4, -0.3, 0.0), Vector3::new(0.1, 0.1, 0.2), Vector3::new(0.5, -0.5, -0.1)] {
            let [u, v] = c.project(&p).expect("in front");
            let (o, d) = c.ray(u, v);
            let t = (p - o).dot(&d);
            assert!((o + d * t - p).norm() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn look_at_puts_the_target_on_the_principal_point() {
        let c = cam();
        let [u, v] = c.project(&Vector3::new(0.35, -0.25, 0.0)).expect("in front");
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9, "{u} {v}");
    }

    #[test]
    fn pose_round_trips_through_toml() {
        let c = cam();
        let s = toml::to_string(&c).expect("ser");
        let back: Camera = toml::from_str(&s).expect("de");
        assert!((back.pose.rotation.matrix() - c.pose.rotation.matrix()).norm() < 1e-12);
        let bad = "[intrinsics]\nwidth_px = 1\nheight_px = 1\nfx_px = 1.0\nfy_px = 1.0\ncx_px = 0.0\ncy_px = 0.0\n[pose]\nposition_m = [0.0, 0.0, 1.0]\nlook_at_m = [0.0, 0.0, 1.0]\n";
        let e = toml::from_str::<Camera>(bad).expect_err("degenerate");
        assert!(e.to_string().contains("must differ"), "{e}");
    }
}
