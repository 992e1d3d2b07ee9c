//! What perception publishes, shared by the state handler and a live feed's thread.

use std::sync::Mutex;

use bus::{Pub, Throttled};
use protocol::{ArmState, ObstacleSet, Skeleton, TaskTargetMsg};

use crate::ScenarioSource;

/// The lock of the shared output (a panic elsewhere poisons nothing we cannot go on with).
pub(crate) fn lock(out: &Mutex<PerceiveOut>) -> std::sync::MutexGuard<'_, PerceiveOut> {
    out.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// What perception publishes, and the source behind it.
pub(crate) struct PerceiveOut {
    pub(crate) source: ScenarioSource,
    pub(crate) obstacles_pub: Pub<ObstacleSet>,
    pub(crate) skeleton_pub: Pub<Skeleton>,
    pub(crate) target_pubs: Vec<Pub<TaskTargetMsg>>,
    pub(crate) last_obstacles_ns: Option<u64>,
    /// Cell time of the newest state (s): the stamp of skeletons from a live feed.
    pub(crate) now_s: f64,
    pub(crate) failed: Throttled,
}

impl PerceiveOut {
    /// Skeleton and obstacles when `min_gap_ns` passed since the last (or time went back),
    /// targets always.
    pub(crate) fn answer(&mut self, state: &ArmState, min_gap_ns: u64) {
        let t = state.stamp_ns as f64 / 1e9;
        self.now_s = t;
        self.source.set_state(0, &state.q_rad);
        let due =
            self.last_obstacles_ns.is_none_or(|l| state.stamp_ns < l || state.stamp_ns.saturating_sub(l) >= min_gap_ns);
        let mut result = Ok(());
        let skeleton = self.source.play(t).cloned();
        if due {
            if let Some(sk) = &skeleton {
                result = self.skeleton_pub.put_blocking(sk);
            }
            let mut set = self.source.obstacles(t);
            set.sent_ns = state.stamp_ns;
            result = result.and(self.obstacles_pub.put_blocking(&set));
            self.last_obstacles_ns = Some(state.stamp_ns);
        }
        for (a, p) in self.target_pubs.iter().enumerate() {
            result = result.and(p.put_blocking(&self.source.target(a, t)));
        }
        self.warn_if_failed(result);
    }

    /// Publish a skeleton from a live feed.
    pub(crate) fn publish_skeleton(&mut self, sk: &Skeleton) {
        let r = self.skeleton_pub.put_blocking(sk);
        self.warn_if_failed(r);
    }

    fn warn_if_failed(&mut self, result: Result<(), bus::BusError>) {
        if let Err(e) = result {
            self.failed.warn(|n| tracing::warn!(suppressed = n, "cannot publish: {e}"));
        }
    }
}
