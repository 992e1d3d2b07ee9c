//! The figures the services write and the console reads.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// The simulator's figures of one arm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimFigures {
    /// Steps taken.
    pub steps: u64,
    /// Simulated time (s).
    pub t_s: f64,
    /// The rate it steps at (Hz).
    pub nominal_hz: f64,
    /// Watchdog holds since start.
    pub holds: u64,
    /// Held now (no fresh command).
    pub held: bool,
    /// Commands dropped as too old.
    pub stale_commands: u64,
}

/// The controller's figures of one arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlFigures {
    /// States answered.
    pub answered: u64,
    /// The scenario's control rate (Hz).
    pub nominal_hz: f64,
    /// The method in force ("PT", …).
    pub method: &'static str,
    /// Distance of the nearest critical point of the last step (m; infinite without one).
    pub min_distance_m: f64,
    /// Its link.
    pub link: Option<u16>,
    /// What it keeps away from ("obstacle 3", "other arm", …).
    pub avoided: &'static str,
    /// The method's largest activation over the critical points of the last step.
    pub activation: f64,
    /// Nearest distance over the run (m; infinite without one).
    pub closest_m: f64,
    /// Link of that nearest distance.
    pub closest_link: Option<u16>,
    /// Perception stale now (task stopped).
    pub stale: bool,
    /// Task aborted (EX, AP).
    pub aborted: bool,
    /// Bad messages dropped, all topics.
    pub drops: u64,
    /// States never seen (gaps in their `seq`).
    pub lost_states: u64,
    /// Compute time of the last step (ns).
    pub compute_ns: u64,
}

impl Default for ControlFigures {
    fn default() -> Self {
        Self {
            answered: 0,
            nominal_hz: 0.0,
            method: "",
            min_distance_m: f64::INFINITY,
            link: None,
            avoided: "",
            activation: 0.0,
            closest_m: f64::INFINITY,
            closest_link: None,
            stale: false,
            aborted: false,
            drops: 0,
            lost_states: 0,
            compute_ns: 0,
        }
    }
}

/// Everything known of one arm in this process.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmFigures {
    /// From the simulator, when it runs in this process.
    pub sim: Option<SimFigures>,
    /// From the controller, when it runs in this process.
    pub control: Option<ControlFigures>,
}

/// One arm's slot on the board, held by the service that writes it.
#[derive(Debug, Clone)]
pub struct Slot(Arc<Mutex<ArmFigures>>);

impl Slot {
    /// Update the simulator's figures.
    pub fn sim(&self, update: impl FnOnce(&mut SimFigures)) {
        let mut f = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        update(f.sim.get_or_insert_with(SimFigures::default));
    }

    /// Update the controller's figures.
    pub fn control(&self, update: impl FnOnce(&mut ControlFigures)) {
        let mut f = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        update(f.control.get_or_insert_with(ControlFigures::default));
    }
}

/// The figures of every arm of the services in this process.
#[derive(Debug)]
pub struct Board {
    started: Instant,
    arms: Mutex<Vec<(String, Slot)>>,
    late_periods: AtomicU64,
}

impl Board {
    /// An empty board; its clock starts now.
    pub fn new() -> Arc<Self> {
        Arc::new(Self { started: Instant::now(), arms: Mutex::new(Vec::new()), late_periods: AtomicU64::new(0) })
    }

    /// The slot of arm `name`, made on first use (the simulator and the controller of one
    /// process share it).
    pub fn arm(&self, name: &str) -> Slot {
        let mut arms = self.arms.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((_, s)) = arms.iter().find(|(n, _)| n == name) {
            return s.clone();
        }
        let s = Slot(Arc::new(Mutex::new(ArmFigures::default())));
        arms.push((name.to_string(), s.clone()));
        s
    }

    /// The simulator woke more than a period late once more.
    pub fn late_period(&self) {
        self.late_periods.fetch_add(1, Ordering::Relaxed);
    }

    /// Periods the simulator woke more than a period late.
    pub fn late_periods(&self) -> u64 {
        self.late_periods.load(Ordering::Relaxed)
    }

    /// Wall time since the board was made.
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// Every arm's figures now, in the order the arms were first named.
    pub fn snapshot(&self) -> Vec<(String, ArmFigures)> {
        let arms = self.arms.lock().unwrap_or_else(PoisonError::into_inner);
        arms.iter().map(|(n, s)| (n.clone(), *s.0.lock().unwrap_or_else(PoisonError::into_inner))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulator_and_controller_of_one_arm_share_its_slot() {
        let b = Board::new();
        b.arm("left").sim(|f| f.steps = 3);
        b.arm("right").sim(|f| f.steps = 1);
        b.arm("left").control(|f| f.answered = 2);
        let s = b.snapshot();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].0, "left");
        assert_eq!(s[0].1.sim.map(|f| f.steps), Some(3));
        assert_eq!(s[0].1.control.map(|f| f.answered), Some(2));
        assert_eq!(s[1].1.control, None);
        b.late_period();
        assert_eq!(b.late_periods(), 1);
    }
}
