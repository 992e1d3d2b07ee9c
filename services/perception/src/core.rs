//! Perception's pure core: the arms' states in, the messages of one state out — the person's
//! skeleton, the obstacles, what the camera found in a new frame (and the frame), every
//! arm's task target — with no I/O and no clock but the states' stamps. The perception
//! service ([`crate::run`]) and the in-process cell (`veer::inprocess`) both call
//! [`PerceptionCore::step`], as they call `ControlCore` and `SimCore`: one schedule,
//! written once, so the two send the same messages (`tests/system/perception_core.rs`).
//!
//! One state, in this order:
//! 1. the arms' states ([`PerceptionCore::set_state`] for the others first, the clock's in
//!    [`PerceptionCore::step`]): a camera's self-filter and occlusion follow them;
//! 2. the person's capture played to the state's time: the skeleton, the limbs, the
//!    imitation targets;
//! 3. the camera: a frame due then is rendered (or taken from a folder, a recording or a
//!    device) and goes through its pipeline, with the limbs among what it sees;
//! 4. the obstacles, with the skeleton: at most every `min_gap_ns` of cell time (0: every
//!    state), and at once after a new frame (waiting for the next slot would add up to a
//!    period of latency);
//! 5. every arm's task target, at every state;
//! 6. the frame as an image, when one is due ([`Outputs::image_due`]): made by the caller
//!    with [`PerceptionCore::take_image`] after it sent the rest, so that encoding it (a
//!    JPEG takes milliseconds) never holds the obstacles back.

use protocol::{ArmState, CameraDetections, CameraImage, ObstacleSet, Skeleton, TaskTargetMsg};

use crate::Scene;

/// The camera's frames dropped since the last report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameDrops {
    /// Frames dropped so far.
    pub dropped: u64,
    /// Frames used so far.
    pub frames: u64,
    /// Why the newest was dropped.
    pub why: String,
}

/// The camera's frames ended (a folder or recording at its end, a device gone).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramesEnded {
    /// Why.
    pub why: String,
    /// Frames used.
    pub frames: u64,
    /// Frames dropped.
    pub dropped: u64,
}

/// What perception sends for one state ([`PerceptionCore::step`] fills it; reused).
#[derive(Debug, Default)]
pub struct Outputs {
    /// The person's skeleton, when the obstacles go out and there is a person.
    pub skeleton: Option<Skeleton>,
    /// The obstacles, when due.
    pub obstacles: Option<ObstacleSet>,
    /// What the camera found in a new frame.
    pub detections: Option<CameraDetections>,
    /// Whether that frame is due as an image (at most every `image_gap_ns`):
    /// [`PerceptionCore::take_image`] makes it.
    pub image_due: bool,
    /// Every arm's task target.
    pub targets: Vec<TaskTargetMsg>,
    /// Frames dropped since the last report.
    pub dropped: Option<FrameDrops>,
    /// The camera's frames ended (reported once).
    pub ended: Option<FramesEnded>,
}

impl Outputs {
    fn clear(&mut self) {
        self.skeleton = None;
        self.obstacles = None;
        self.detections = None;
        self.image_due = false;
        self.targets.clear();
        self.dropped = None;
        self.ended = None;
    }
}

/// Whether `gap_ns` of cell time passed from `last` to `now_ns` (or time went back, or there
/// was none).
fn gap_passed(last: Option<u64>, now_ns: u64, gap_ns: u64) -> bool {
    last.is_none_or(|l| now_ns < l || now_ns - l >= gap_ns)
}

/// Perception's schedule over its [`Scene`].
#[derive(Debug)]
pub struct PerceptionCore {
    scene: Scene,
    /// Shortest gap between camera frames sent as images (ns; `None`: never).
    image_gap_ns: Option<u64>,
    /// Images raw (RGB8, 16-bit depth) rather than compressed (JPEG, PNG).
    raw_images: bool,
    last_obstacles_ns: Option<u64>,
    last_image_ns: Option<u64>,
    /// Camera frames (used and dropped) reported so far.
    frames_reported: u64,
    drops_reported: u64,
    ended_reported: bool,
}

impl PerceptionCore {
    /// The core over `scene`, sending a camera frame as an image at most every
    /// `image_gap_ns` of cell time (`None`: never).
    pub fn new(scene: Scene, image_gap_ns: Option<u64>) -> Self {
        Self {
            scene,
            image_gap_ns,
            raw_images: false,
            last_obstacles_ns: None,
            last_image_ns: None,
            frames_reported: 0,
            drops_reported: 0,
            ended_reported: false,
        }
    }

    /// Images raw (`true`: RGB8 with the frame's pixels moved in, 16-bit depth; for viewers
    /// and recorders of this host, through shared memory) or compressed (JPEG, 16-bit PNG:
    /// the default, 24 kB a colour frame for thin links and small recordings).
    pub fn with_raw_images(mut self, raw: bool) -> Self {
        self.raw_images = raw;
        self
    }

    /// The frame due as an image ([`Outputs::image_due`]), made now (taken: once a frame);
    /// `Err` says why it could not be encoded.
    pub fn take_image(&mut self) -> Option<Result<CameraImage, String>> {
        let raw = self.raw_images;
        self.scene.camera()?.take_image(raw)
    }

    /// The scene (to set a live person or a camera's frames up, to read its counts).
    pub fn scene(&mut self) -> &mut Scene {
        &mut self.scene
    }

    /// The state of arm `arm` (not the clock's): the camera follows it.
    pub fn set_state(&mut self, arm: usize, q_rad: &[f64]) {
        self.scene.set_state(arm, q_rad);
    }

    /// Perception's answer to `clock`, the state of the first arm (the cell's clock): into
    /// `out`, in the order of the module's docs. The obstacles (and the skeleton) when
    /// `min_gap_ns` passed since the last, or a new camera frame came; targets always.
    pub fn step(&mut self, clock: &ArmState, min_gap_ns: u64, out: &mut Outputs) {
        out.clear();
        let now_ns = clock.stamp_ns;
        let t_s = protocol::s_of_ns(now_ns);
        self.scene.set_state(0, &clock.q_rad);
        let played = self.scene.play(t_s).is_some();
        let mut due = gap_passed(self.last_obstacles_ns, now_ns, min_gap_ns);
        // A camera is looked at on every state; through it the obstacles are what it saw.
        let seen = match self.scene.camera().map(|c| c.counts()) {
            Some((frames, dropped, _)) => {
                let set = self.scene.obstacles(t_s);
                due |= self.scene.camera().is_some_and(|c| c.counts().0 + c.counts().1 > frames + dropped);
                Some(set)
            }
            None => None,
        };
        if due {
            let mut set = seen.unwrap_or_else(|| self.scene.obstacles(t_s));
            set.sent_ns = now_ns;
            out.obstacles = Some(set);
            // The skeleton just played, copied only when it goes out (at the obstacle rate).
            out.skeleton = if played { self.scene.human().and_then(|h| h.newest().cloned()) } else { None };
            self.last_obstacles_ns = Some(now_ns);
            self.camera_report(out);
        }
        for a in 0..self.scene.arms() {
            out.targets.push(self.scene.target(a, t_s));
        }
    }

    /// What the camera found in a new frame (and the frame, when an image is due), frames
    /// dropped since the last report, and the end of its frames (once).
    fn camera_report(&mut self, out: &mut Outputs) {
        let Some(cam) = self.scene.camera() else { return };
        let (frames, dropped, why) = cam.counts();
        if frames + dropped > self.frames_reported {
            self.frames_reported = frames + dropped;
            let stamp_ns = cam.detections().stamp_ns;
            let due = self.image_gap_ns.is_some_and(|gap_ns| gap_passed(self.last_image_ns, stamp_ns, gap_ns));
            if due {
                self.last_image_ns = Some(stamp_ns);
            }
            out.detections = Some(cam.detections().clone());
            out.image_due = due;
        }
        if dropped > self.drops_reported {
            self.drops_reported = dropped;
            out.dropped = Some(FrameDrops { dropped, frames, why: why.unwrap_or_default().to_string() });
        }
        if !cam.live() && !self.ended_reported {
            self.ended_reported = true;
            out.ended = Some(FramesEnded { why: cam.ended().unwrap_or_default().to_string(), frames, dropped });
        }
    }
}
