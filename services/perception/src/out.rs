//! What perception publishes, shared by the state handler and a live feed's thread.

use std::sync::Mutex;

use bus::{Pub, Throttled};
use protocol::{ArmState, CameraDetections, CameraImage, ObstacleSet, Skeleton, TaskTargetMsg};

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
    /// The targets again, batched for watchers (the viewer bridge).
    pub(crate) target_batches: Vec<bus::Batcher<TaskTargetMsg>>,
    pub(crate) last_obstacles_ns: Option<u64>,
    /// Cell time of the newest state (s): the stamp of skeletons from a live feed.
    pub(crate) now_s: f64,
    pub(crate) failed: Throttled,
    pub(crate) image_pub: Pub<CameraImage>,
    pub(crate) detections_pub: Pub<CameraDetections>,
    /// Shortest gap between published camera frames (ns; `None`: never).
    pub(crate) image_gap_ns: Option<u64>,
    pub(crate) last_image_ns: Option<u64>,
    /// Camera frames whose detections are published.
    pub(crate) frames_published: u64,
    /// Camera frames dropped so far (reported).
    pub(crate) frames_dropped: u64,
    pub(crate) frame_drops: Throttled,
    pub(crate) camera_ended: bool,
}

impl PerceiveOut {
    /// Skeleton and obstacles when `min_gap_ns` passed since the last (or time went back),
    /// targets always.
    pub(crate) fn answer(&mut self, state: &ArmState, min_gap_ns: u64) {
        let t = state.stamp_ns as f64 / 1e9;
        self.now_s = t;
        self.source.set_state(0, &state.q_rad);
        let mut due =
            self.last_obstacles_ns.is_none_or(|l| state.stamp_ns < l || state.stamp_ns.saturating_sub(l) >= min_gap_ns);
        // A camera is looked at on every state, and a new frame's obstacles go out at once
        // (not at the next publication slot: that would add up to a period of latency).
        let mut seen = None;
        if let Some(before) = self.source.camera().map(|c| c.counts().0 + c.counts().1) {
            let set = self.source.obstacles(t);
            due |= self.source.camera().is_some_and(|c| c.counts().0 + c.counts().1 > before);
            seen = Some(set);
        }
        let mut result = Ok(());
        let skeleton = self.source.play(t).cloned();
        if due {
            if let Some(sk) = &skeleton {
                result = self.skeleton_pub.put_blocking(sk);
            }
            let mut set = seen.unwrap_or_else(|| self.source.obstacles(t));
            set.sent_ns = state.stamp_ns;
            result = result.and(self.obstacles_pub.put_blocking(&set));
            self.report_camera();
            self.last_obstacles_ns = Some(state.stamp_ns);
        }
        for (a, (p, b)) in self.target_pubs.iter().zip(&self.target_batches).enumerate() {
            let target = self.source.target(a, t);
            result = result.and(p.put_blocking(&target));
            b.push(target);
        }
        self.warn_if_failed(result);
    }

    /// Publish a skeleton from a live feed.
    pub(crate) fn publish_skeleton(&mut self, sk: &Skeleton) {
        let r = self.skeleton_pub.put_blocking(sk);
        self.warn_if_failed(r);
    }

    /// Publish what the camera saw in a new frame (its image at most every `image_gap_ns`);
    /// say when it drops a frame (at most once a second, with the count) or ends.
    fn report_camera(&mut self) {
        let Some(cam) = self.source.camera() else { return };
        let (frames, dropped) = (cam.counts().0, cam.counts().1);
        let why = cam.counts().2.unwrap_or("").to_string();
        let live = cam.live();
        let ended = cam.ended().unwrap_or("").to_string();
        let mut publish = None;
        if frames + dropped > self.frames_published {
            self.frames_published = frames + dropped;
            let stamp = cam.detections().stamp_ns;
            let due = self
                .image_gap_ns
                .is_some_and(|gap| self.last_image_ns.is_none_or(|l| stamp < l || stamp.saturating_sub(l) >= gap));
            let image = if due { cam.image() } else { None };
            if image.is_some() {
                self.last_image_ns = Some(stamp);
            }
            publish = Some((cam.detections().clone(), image));
        }
        if let Some((detections, image)) = publish {
            let mut result = self.detections_pub.put_blocking(&detections);
            match image {
                Some(Ok(img)) => result = result.and(self.image_pub.put_blocking(&img)),
                Some(Err(e)) => tracing::warn!("cannot encode the camera frame: {e}"),
                None => {}
            }
            self.warn_if_failed(result);
        }
        if dropped > self.frames_dropped {
            self.frames_dropped = dropped;
            self.frame_drops.warn(|n| tracing::warn!(dropped, frames, suppressed = n, "camera frame dropped: {why}"));
        }
        if !live && !self.camera_ended {
            self.camera_ended = true;
            tracing::warn!(
                frames,
                dropped,
                "camera frames ended ({ended}): the obstacles age, the controllers will stop the task"
            );
        }
    }

    fn warn_if_failed(&mut self, result: Result<(), bus::BusError>) {
        if let Err(e) = result {
            self.failed.warn(|n| tracing::warn!(suppressed = n, "cannot publish: {e}"));
        }
    }
}
