//! Tunables of the simulator service (`veer/<cell>/params/sim`).

use serde::{Deserialize, Serialize};

use crate::SimCore;

/// What can be changed while the simulator runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// Control rate: the simulator steps and publishes state at this rate (Hz); from
    /// [`SimCore::MIN_RATE_HZ`] to [`SimCore::MAX_RATE_HZ`]. Default: the scenario's.
    pub control_rate_hz: f64,
}

impl SimParams {
    /// Check the ranges (the message names the parameter and the value).
    pub fn validate(&self) -> Result<(), String> {
        SimCore::check_rate_hz(self.control_rate_hz).map_err(|e| e.to_string())
    }
}
