//! What the bridge draws with: the cell ([`CellView`], [`ArmView`]), the controllers'
//! distances ([`Thresholds`]) and the bridge's own parameters ([`BridgeParams`], TOML).

use serde::{Deserialize, Serialize};
use sim::ArmModel;

use crate::ViewerError;

/// Distances of a controller that colour the obstacles and draw the lines of the distance
/// plot (m): the influence distance `d_i`, the critical distance `d_m`, the blocking
/// distance `d_b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Influence distance `d_i` (m).
    pub d_i_m: f64,
    /// Critical distance `d_m` (m).
    pub d_m_m: f64,
    /// Blocking distance `d_b` (m).
    pub d_b_m: f64,
}

/// One arm of the cell as the bridge draws it.
#[derive(Debug, Clone)]
pub struct ArmView {
    /// Key chunk of the arm (`veer/<cell>/arm/<name>/…`).
    pub name: String,
    /// Its model, base pose included.
    pub model: ArmModel,
    /// Its controller's distances.
    pub thresholds: Thresholds,
}

/// The cell as the bridge draws it.
#[derive(Debug, Clone)]
pub struct CellView {
    /// The arms, in the cell's order.
    pub arms: Vec<ArmView>,
    /// Ids of the obstacles standing on the force sensor (the rod): the sensor reading is
    /// drawn at them.
    pub sensor_obstacles: Vec<u32>,
    /// The scenario's obstacle camera, if any (a `camera` tab shows its frames).
    pub camera: Option<scenario::camera::CameraKind>,
}

/// Tunables of the bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeParams {
    /// Rate of the 3D scene (Hz of simulated time). Scalars go at the full message rate.
    /// Default 50.
    pub scene_rate_hz: f64,
    /// Points kept in each end-effector trail and target path, one per scene frame.
    /// Default 100 (2 s at the default scene rate).
    pub trail_points: usize,
    /// Arrow length per newton of the force arrows (m/N). Default 0.002.
    pub force_scale_m_per_n: f64,
    /// Longest force arrow (m): larger forces are drawn at this length (their labels give
    /// the value). Default 0.4.
    pub max_arrow_m: f64,
    /// Length of the joint-frame axes (m). Default 0.05.
    pub frame_axis_m: f64,
    /// Scalars are buffered per entity and sent as one Rerun chunk every this much
    /// simulated time (s). Default 0.05. Shorter: plots lag less behind a live run; longer:
    /// fewer chunks, less CPU.
    pub batch_period_s: f64,
}

impl Default for BridgeParams {
    fn default() -> Self {
        Self {
            scene_rate_hz: 50.0,
            trail_points: 100,
            force_scale_m_per_n: 0.002,
            max_arrow_m: 0.4,
            frame_axis_m: 0.05,
            batch_period_s: 0.1,
        }
    }
}

impl BridgeParams {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), ViewerError> {
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok { Ok(()) } else { Err(ViewerError::Param { name, value, expected }) }
        };
        let r = self.scene_rate_hz;
        check("scene_rate_hz", r, r.is_finite() && r > 0.0 && r <= 10_000.0, "finite, above 0, at most 10000")?;
        let b = self.batch_period_s;
        check("batch_period_s", b, (0.0..=10.0).contains(&b), "finite, from 0 to 10")?;
        let n = self.trail_points as f64;
        check("trail_points", n, self.trail_points <= 1_000_000, "at most 1000000")?;
        for (name, v) in [
            ("force_scale_m_per_n", self.force_scale_m_per_n),
            ("max_arrow_m", self.max_arrow_m),
            ("frame_axis_m", self.frame_axis_m),
        ] {
            check(name, v, v.is_finite() && v > 0.0, "finite and > 0")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_named() {
        let e = BridgeParams { scene_rate_hz: f64::NAN, ..BridgeParams::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("scene_rate_hz` = NaN"), "{e}");
        assert!(BridgeParams::default().validate().is_ok());
    }
}
