//! The simulator service's pure core: [`SimCore`] steps a `sim::World` one control period at a time behind `protocol`
//! messages: it publishes [`ArmState`] and [`Contacts`], takes [`ArmCommand`]s, and holds an
//! arm (zero velocity, gravity compensated) when no command arrived for
//! [`SimCore::hold_after_periods`] control periods (default 3), resuming when commands
//! return. No I/O and no clock: [`crate::run`] wires it to the bus in real time or
//! lockstep, `veer scenario run` steps it in process; both through [`scenario::Stepper`] when
//! deterministic (it is the stepper's [`scenario::Plant`]).

use protocol::{ArmCommand, ArmState, CommandMode, ContactMsg, Contacts, SCHEMA_VERSION};
use sim::world::{ControlMode, World, WorldError};

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// No such arm.
    #[error("no arm {0}")]
    Arm(usize),
    /// Wrong joint count.
    #[error("arm {arm}: command has {got} values, the arm has {expected} joints")]
    Joints {
        /// Arm.
        arm: usize,
        /// Count given.
        got: usize,
        /// Joint count.
        expected: usize,
    },
    /// A value is not finite.
    #[error("arm {arm}: command value {index} is not finite")]
    NonFinite {
        /// Arm.
        arm: usize,
        /// Index.
        index: usize,
    },
    /// A command for a state too old to act on (it came late: a link that came back
    /// delivers what it queued in a burst), or older than one already applied.
    #[error(
        "arm {arm}: command for state {seq} dropped at state {current}: {}",
        if *out_of_order { "older than one already applied".to_string() } else { format!("more than {max_age} periods old") }
    )]
    Stale {
        /// Arm.
        arm: usize,
        /// The state it answers.
        seq: u64,
        /// The current state.
        current: u64,
        /// The age allowed (periods).
        max_age: u32,
        /// Older than the last applied (rather than too old).
        out_of_order: bool,
    },
    /// A command for a state not published yet.
    #[error("arm {arm}: command for state {seq}, but the current state is {current}")]
    Future {
        /// Arm.
        arm: usize,
        /// The state it claims to answer.
        seq: u64,
        /// The current state.
        current: u64,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Watchdog {
    /// Periods since the last fresh command.
    stale_periods: u32,
    /// A command was ever received.
    commanded: bool,
    held: bool,
}

/// A control rate that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("control rate {0} Hz is invalid: finite, from {min} to {max} Hz", min = SimCore::MIN_RATE_HZ, max = SimCore::MAX_RATE_HZ)]
pub struct RateError(pub f64);

/// The simulator of a cell, one control period per [`SimCore::step`].
#[derive(Debug, Clone)]
pub struct SimCore {
    world: World,
    seq: u64,
    stamp_ns: u64,
    dt_s: f64,
    substeps: u32,
    watchdogs: Vec<Watchdog>,
    fresh: Vec<bool>,
    last_applied: Vec<Option<u64>>,
    stale: Vec<u64>,
    /// Per arm: the period of its first command, and the periods with a fresh command since.
    answered: Vec<(Option<u64>, u64)>,
    /// Hold an arm after this many control periods without a command (default
    /// [`Self::HOLD_AFTER_PERIODS`]).
    pub hold_after_periods: u32,
    /// A command answering a state more than this many periods before the current one is
    /// dropped (default [`Self::HOLD_AFTER_PERIODS`], the watchdog's hold: what the watchdog
    /// would not wait for is never applied late).
    pub max_command_age_periods: u32,
}

impl SimCore {
    /// Control periods without a command after which the watchdog holds an arm (the safety
    /// rule of ARCHITECTURE.md).
    pub const HOLD_AFTER_PERIODS: u32 = 3;

    /// A core stepping `world` at `control_rate_hz`, `substeps` physics steps a period.
    pub fn new(world: World, control_rate_hz: f64, substeps: u32) -> Self {
        let n = world.arms.len();
        Self {
            world,
            seq: 0,
            stamp_ns: 0,
            dt_s: 1.0 / control_rate_hz,
            substeps: substeps.max(1),
            watchdogs: vec![Watchdog::default(); n],
            fresh: vec![false; n],
            last_applied: vec![None; n],
            stale: vec![0; n],
            answered: vec![(None, 0); n],
            hold_after_periods: Self::HOLD_AFTER_PERIODS,
            max_command_age_periods: Self::HOLD_AFTER_PERIODS,
        }
    }

    /// The world (for metrics and plots).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Control period (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Slowest control rate [`SimCore::set_rate_hz`] takes (Hz).
    pub const MIN_RATE_HZ: f64 = 1.0;
    /// Fastest control rate [`SimCore::set_rate_hz`] takes (Hz).
    pub const MAX_RATE_HZ: f64 = 10_000.0;

    /// Whether `rate_hz` is a control rate [`SimCore::set_rate_hz`] takes.
    pub fn check_rate_hz(rate_hz: f64) -> Result<(), RateError> {
        if rate_hz.is_finite() && (Self::MIN_RATE_HZ..=Self::MAX_RATE_HZ).contains(&rate_hz) {
            Ok(())
        } else {
            Err(RateError(rate_hz))
        }
    }

    /// Change the control rate from the next step on (the physics sub-steps per period stay).
    pub fn set_rate_hz(&mut self, rate_hz: f64) -> Result<(), RateError> {
        Self::check_rate_hz(rate_hz)?;
        self.dt_s = 1.0 / rate_hz;
        Ok(())
    }

    /// Sequence number of the current state.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// Stamp of the current state (ns): the sum of the periods stepped, each rounded to
    /// integer nanoseconds (`seq · dt` at a constant rate), so every service derives the same
    /// time from it.
    pub fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }

    /// Time of the current state (s), from its stamp.
    pub fn t_s(&self) -> f64 {
        protocol::s_of_ns(self.stamp_ns())
    }

    /// Whether arm `arm` is held by the watchdog.
    pub fn held(&self, arm: usize) -> bool {
        self.watchdogs.get(arm).is_some_and(|w| w.held)
    }

    /// The state of arm `arm` now.
    pub fn state(&self, arm: usize) -> ArmState {
        let a = &self.world.arms[arm];
        ArmState {
            version: SCHEMA_VERSION,
            seq: self.seq,
            stamp_ns: self.stamp_ns(),
            q_rad: a.state.q.as_slice().to_vec(),
            qd_rad_s: a.state.qd.as_slice().to_vec(),
            tau_nm: a.applied_torque.as_slice().to_vec(),
            bumpers: a.bumpers.clone(),
            contact_points_m: a.link_contact_point.iter().map(|p| (*p).into()).collect(),
            held: self.held(arm),
        }
    }

    /// The contacts and force-sensor reading of the last step.
    pub fn contacts(&self) -> Contacts {
        Contacts {
            version: SCHEMA_VERSION,
            stamp_ns: self.stamp_ns(),
            contacts: self
                .world
                .contacts
                .iter()
                .map(|c| ContactMsg {
                    arm: c.arm as u16,
                    link: c.link as u16,
                    point_m: c.point.into(),
                    force_n: c.force_n.into(),
                })
                .collect(),
            sensor_force_n: self.world.sensor_force_n.into(),
        }
    }

    /// Periods of arm `arm` that had a fresh command, and the periods stepped since its
    /// first command (both 0 before any).
    pub fn answered_periods(&self, arm: usize) -> (u64, u64) {
        match self.answered.get(arm) {
            Some(&(Some(first), n)) => (n, self.seq - first),
            _ => (0, 0),
        }
    }

    /// Commands of arm `arm` dropped as stale or out of order so far.
    pub fn stale_commands(&self, arm: usize) -> u64 {
        self.stale.get(arm).copied().unwrap_or(0)
    }

    /// Apply a command to arm `arm` (zero-order hold until the next one). A command for a
    /// state more than [`Self::max_command_age_periods`] old, or older than the last one
    /// applied, is dropped and counted ([`Self::stale_commands`]): it moves nothing.
    pub fn command(&mut self, arm: usize, cmd: &ArmCommand) -> Result<(), CommandError> {
        let a = self.world.arms.get_mut(arm).ok_or(CommandError::Arm(arm))?;
        let current = self.seq;
        if cmd.seq > current {
            return Err(CommandError::Future { arm, seq: cmd.seq, current });
        }
        let max_age = self.max_command_age_periods;
        let out_of_order = self.last_applied[arm].is_some_and(|l| cmd.seq < l);
        if out_of_order || current - cmd.seq > u64::from(max_age) {
            self.stale[arm] += 1;
            return Err(CommandError::Stale { arm, seq: cmd.seq, current, max_age, out_of_order });
        }
        let n = a.model.dof();
        if cmd.values.len() != n {
            return Err(CommandError::Joints { arm, got: cmd.values.len(), expected: n });
        }
        if let Some(index) = cmd.values.iter().position(|v| !v.is_finite()) {
            return Err(CommandError::NonFinite { arm, index });
        }
        a.command.copy_from_slice(&cmd.values);
        a.mode = match cmd.mode {
            CommandMode::Velocity => ControlMode::Velocity,
            CommandMode::Torque => ControlMode::Torque,
        };
        self.fresh[arm] = true;
        self.last_applied[arm] = Some(cmd.seq);
        Ok(())
    }

    /// Advance one control period. An arm without a fresh command for
    /// `hold_after_periods` periods is held; a fresh command releases it.
    pub fn step(&mut self) -> Result<(), WorldError> {
        for (a, arm) in self.world.arms.iter_mut().enumerate() {
            let w = &mut self.watchdogs[a];
            if self.fresh[a] {
                let (first, n) = &mut self.answered[a];
                first.get_or_insert(self.seq);
                *n += 1;
                w.stale_periods = 0;
                w.commanded = true;
                w.held = false;
            } else {
                w.stale_periods = w.stale_periods.saturating_add(1);
                if w.stale_periods >= self.hold_after_periods || !w.commanded {
                    w.held = true;
                }
            }
            if w.held {
                arm.mode = ControlMode::Hold;
            }
            self.fresh[a] = false;
        }
        let sub = self.dt_s / self.substeps as f64;
        for _ in 0..self.substeps {
            self.world.step(sub)?;
        }
        self.seq += 1;
        self.stamp_ns += protocol::ns_of_s(self.dt_s);
        Ok(())
    }
}

impl scenario::Plant for SimCore {
    fn world(&self) -> &World {
        SimCore::world(self)
    }

    fn seq(&self) -> u64 {
        SimCore::seq(self)
    }

    fn t_s(&self) -> f64 {
        SimCore::t_s(self)
    }

    fn command(&mut self, arm: usize, cmd: &ArmCommand) -> Result<(), scenario::BoxError> {
        SimCore::command(self, arm, cmd).map_err(Into::into)
    }

    fn step(&mut self) -> Result<(), WorldError> {
        SimCore::step(self)
    }
}
