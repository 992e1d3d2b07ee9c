//! Tunables of the perception service (`veer/<cell>/params/perceive`).

use serde::{Deserialize, Serialize};

/// What can be changed while perception runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceiveParams {
    /// Obstacle publication rate in real time (Hz), from 0.1 to 10 000. Default 30.
    pub obstacle_rate_hz: f64,
}

impl Default for PerceiveParams {
    fn default() -> Self {
        Self { obstacle_rate_hz: 30.0 }
    }
}

impl PerceiveParams {
    /// Check the ranges (the message names the parameter and the value).
    pub fn validate(&self) -> Result<(), String> {
        let r = self.obstacle_rate_hz;
        if r.is_finite() && (0.1..=10_000.0).contains(&r) {
            Ok(())
        } else {
            Err(format!("obstacle_rate_hz = {r} is invalid: finite, from 0.1 to 10000 Hz"))
        }
    }
}
