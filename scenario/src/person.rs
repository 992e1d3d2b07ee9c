//! The person of a scenario (`[human]`): which capture is played, how, where it stands in
//! the cell, and the robustness of the imitation mapping.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The person of a scenario (`[human]`).
///
/// ```toml
/// [human]
/// bvh = "cmu-131-01"           # the built-in CMU capture, or a .bvh file (relative to the scenario)
/// playback = { speed = 1.0, start_s = 0.0, loop = true }
/// placement = { scale = 1.0, up = "y", position_m = [1.2, 0.0, 0.0], yaw_rad = 3.1416 }
/// imitation = { min_confidence = 0.5, max_age_s = 0.5, max_velocity_rad_s = 1.5, max_accel_rad_s2 = 10.0 }
/// limbs = { upper_arm_radius_m = 0.05 }   # publish the limbs as capsule obstacles
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanSpec {
    /// The capture: [`BUILTIN_CAPTURE`] or a BVH file. Default the built-in.
    #[serde(default = "builtin_capture")]
    pub bvh: String,
    /// Speed, start and loop.
    #[serde(default)]
    pub playback: human::Playback,
    /// Units, axes and place of the capture in the cell.
    #[serde(default)]
    pub placement: human::Placement,
    /// Robustness of the imitation mapping.
    #[serde(default)]
    pub imitation: human::ImitationParams,
    /// The person's limbs as capsule obstacles (none when left out).
    #[serde(default)]
    pub limbs: Option<human::limbs::LimbParams>,
}

/// The name of the CMU capture compiled into veer (`data/mocap/cmu_131_01_scaled.bvh`).
pub const BUILTIN_CAPTURE: &str = "cmu-131-01";

fn builtin_capture() -> String {
    BUILTIN_CAPTURE.into()
}

impl HumanSpec {
    /// The capture's file, when it is not the built-in (relative to `dir`).
    pub fn bvh_path(&self, dir: Option<&Path>) -> Option<PathBuf> {
        if self.bvh == BUILTIN_CAPTURE {
            return None;
        }
        let p = Path::new(&self.bvh);
        Some(match dir {
            Some(d) if p.is_relative() => d.join(p),
            _ => p.to_path_buf(),
        })
    }

    /// Read and parse the capture and make its player.
    pub fn player(&self, dir: Option<&Path>) -> Result<human::BvhPlayer, String> {
        let (text, what) = match self.bvh_path(dir) {
            None => (std::borrow::Cow::Borrowed(human::CMU_131_01), BUILTIN_CAPTURE.to_string()),
            Some(p) => (
                std::borrow::Cow::Owned(
                    std::fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()))?,
                ),
                p.display().to_string(),
            ),
        };
        let bvh = human::Bvh::parse(&text).map_err(|e| format!("{what}: {e}"))?;
        human::BvhPlayer::new(bvh, self.playback, self.placement).map_err(|e| format!("{what}: {e}"))
    }
}
