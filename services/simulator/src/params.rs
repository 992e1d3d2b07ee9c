//! The simulator service's parameters: what it runs with ([`SimConfig`], from `veer sim`'s
//! flags or `veer up`'s defaults) and what can be changed while it runs ([`SimParams`],
//! `veer/<cell>/params/sim`).

use std::path::PathBuf;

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

/// What the simulator service runs with besides its scenario, each default written once
/// here ([`SimConfig::DEFAULT`]); `veer sim`'s flags map onto it ([`crate::SimArgs::config`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Stop after this much simulated time (s). Default `None`: the scenario's duration in
    /// lockstep, forever in real time.
    pub duration_s: Option<f64>,
    /// Write metrics.json here when the run ends (lockstep), or realtime.json (real time:
    /// answered periods, the loop's times per arm, CPU time; [`crate::loop_times`]). Default `None`.
    pub out: Option<PathBuf>,
    /// Step at this rate (Hz) instead of the scenario's `control_rate_hz`. Default `None`.
    pub rate_hz: Option<f64>,
    /// Real time: drop a command answering a state more than this many periods before the
    /// current one. Default [`SimCore::HOLD_AFTER_PERIODS`] (3): what the watchdog would not
    /// wait for is never applied late.
    pub max_command_age_periods: u32,
}

impl SimConfig {
    /// The defaults.
    pub const DEFAULT: Self =
        Self { duration_s: None, out: None, rate_hz: None, max_command_age_periods: SimCore::HOLD_AFTER_PERIODS };
}

impl Default for SimConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}
