//! What perception publishes, shared by the state handler and a live feed's thread: the
//! core's [`Outputs`] of each state put on the bus.

use std::sync::Mutex;

use bus::{Pub, Throttled};
use protocol::{ArmState, CameraDetections, CameraImage, ObstacleSet, Skeleton, TaskTargetMsg};

use crate::core::{FrameDrops, FramesEnded, Outputs, PerceptionCore};

/// The lock of the shared output (a panic elsewhere poisons nothing we cannot go on with).
pub(crate) fn lock(out: &Mutex<PerceiveOut>) -> std::sync::MutexGuard<'_, PerceiveOut> {
    out.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// What perception publishes, and the core behind it.
pub(crate) struct PerceiveOut {
    pub(crate) core: PerceptionCore,
    pub(crate) outputs: Outputs,
    pub(crate) obstacles_pub: Pub<ObstacleSet>,
    pub(crate) skeleton_pub: Pub<Skeleton>,
    pub(crate) target_pubs: Vec<Pub<TaskTargetMsg>>,
    /// The targets again, batched for watchers (the viewer bridge).
    pub(crate) target_batches: Vec<bus::Batcher<TaskTargetMsg>>,
    /// Cell time of the newest state (s): the stamp of skeletons from a live feed.
    pub(crate) now_s: f64,
    pub(crate) failed: Throttled,
    pub(crate) image_pub: Pub<CameraImage>,
    pub(crate) detections_pub: Pub<CameraDetections>,
    pub(crate) frame_drops: Throttled,
}

impl PerceiveOut {
    /// The core's answer to the clock's `state` ([`PerceptionCore::step`]), published:
    /// skeleton and obstacles when `min_gap_ns` passed since the last (or a frame came),
    /// what the camera found, targets always.
    pub(crate) fn answer(&mut self, state: &ArmState, min_gap_ns: u64) {
        self.now_s = protocol::s_of_ns(state.stamp_ns);
        self.core.step(state, min_gap_ns, &mut self.outputs);
        let o = &self.outputs;
        let mut result = Ok(());
        if let Some(sk) = &o.skeleton {
            result = self.skeleton_pub.put_blocking(sk);
        }
        if let Some(set) = &o.obstacles {
            result = result.and(self.obstacles_pub.put_blocking(set));
        }
        if let Some(d) = &o.detections {
            result = result.and(self.detections_pub.put_blocking(d));
        }
        if let Some(FrameDrops { dropped, frames, why }) = &o.dropped {
            self.frame_drops.warn(|n| tracing::warn!(dropped, frames, suppressed = n, "camera frame dropped: {why}"));
        }
        if let Some(FramesEnded { why, frames, dropped }) = &o.ended {
            tracing::warn!(
                frames,
                dropped,
                "camera frames ended ({why}): the obstacles age, the controllers will stop the task"
            );
        }
        // The targets move into the batches (the core clears them at the next state).
        for ((p, b), target) in self.target_pubs.iter().zip(&self.target_batches).zip(self.outputs.targets.drain(..)) {
            result = result.and(p.put_blocking(&target));
            b.push(target);
        }
        // The image last: encoding it (milliseconds for a JPEG) holds nothing above back.
        if self.outputs.image_due {
            match self.core.take_image() {
                Some(Ok(img)) => result = result.and(self.image_pub.put_blocking(&img)),
                Some(Err(e)) => tracing::warn!("cannot encode the camera frame: {e}"),
                None => {}
            }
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
