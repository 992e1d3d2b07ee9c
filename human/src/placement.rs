//! Where a source's coordinates sit in the cell: units, up axis, position and heading.
//!
//! A source's point `p` (its own units and axes) becomes `position_m + Rz(yaw) · A · scale · p`
//! in the cell frame (z up, metres), where `A` turns the source's axes into the cell's: for a
//! y-up source (BVH, Kinect, MediaPipe world landmarks) `A (x, y, z) = (z, x, y)`, a proper
//! rotation that keeps y-up's right-handedness (the CMU subject, facing +z with their left
//! at +x, then faces the cell's +x with their left at +y); for a z-up source `A` is the
//! identity.

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// The source's up axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// y up (BVH, Kinect, MediaPipe). Default.
    #[default]
    Y,
    /// z up, like the cell.
    Z,
}

/// A source's frame in the cell. Defaults: metres, y up, at the cell origin, no turn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Placement {
    /// Source units per metre, inverted: metres = `scale` × source units. Default 1.
    pub scale: f64,
    /// The source's up axis. Default y.
    pub up: UpAxis,
    /// Where the source's origin is in the cell (m). Default the origin.
    pub position_m: [f64; 3],
    /// Turn about the cell's z axis (rad). Default 0.
    pub yaw_rad: f64,
}

impl Default for Placement {
    fn default() -> Self {
        Self { scale: 1.0, up: UpAxis::Y, position_m: [0.0; 3], yaw_rad: 0.0 }
    }
}

impl Placement {
    /// Check the values (the message names the field and the value).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(format!("scale = {} must be a positive number", self.scale));
        }
        if !(self.yaw_rad.is_finite() && self.position_m.iter().all(|x| x.is_finite())) {
            return Err(format!("position_m = {:?}, yaw_rad = {} must be finite", self.position_m, self.yaw_rad));
        }
        Ok(())
    }

    /// The cell point of source point `p`.
    pub fn apply(&self, p: &Vector3<f64>) -> [f64; 3] {
        let a = match self.up {
            UpAxis::Y => Vector3::new(p.z, p.x, p.y),
            UpAxis::Z => *p,
        };
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_rad);
        (Vector3::from(self.position_m) + r * (a * self.scale)).into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_becomes_z_up_and_turns() {
        let p = Placement::default();
        assert_eq!(p.apply(&Vector3::new(1.0, 2.0, 3.0)), [3.0, 1.0, 2.0]);
        let turned = Placement { yaw_rad: std::f64::consts::FRAC_PI_2, position_m: [1.0, 0.0, 0.0], scale: 2.0, ..p };
        let q = turned.apply(&Vector3::new(0.0, 0.0, 1.0));
        // Forward (+z source) is +x in the cell, turned 90° to +y, doubled, shifted.
        assert!((Vector3::from(q) - Vector3::new(1.0, 2.0, 0.0)).norm() < 1e-12, "{q:?}");
        assert!(Placement { scale: 0.0, ..p }.validate().unwrap_err().contains("scale = 0"));
        assert!(Placement { yaw_rad: f64::NAN, ..p }.validate().is_err());
    }
}
