//! The bridge proper: messages in, Rerun archetypes out (see the crate docs for what goes
//! where).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::Vector3;
use protocol::{ArmCommand, ArmState, Contacts, ControllerStatus, ObstacleSet, Skeleton, TargetKind, TaskTargetMsg};
use rerun::{RecordingStream, SeriesLines, TextLog};
use sim::distance::ArmGeometry;
use sim::{ArmData, ArmModel};

use crate::layout::{self, ArmPaths};
use crate::{TIMELINE, ViewerError};

mod batch;
mod camera;
mod config;
mod copy;
mod palette;
mod rate;
mod scene;
mod series;
mod status;

use batch::{Frames, ScalarRows, SeriesId};
pub use config::{ArmView, BridgeParams, CellView, Thresholds};
use palette::{ORANGE, RED};
use rate::RateMeter;
use series::ArmSeries;

struct ArmTrack {
    /// Shared, so logging borrows no `String` copies per message.
    paths: Arc<ArmPaths>,
    model: ArmModel,
    data: ArmData,
    geometry: ArmGeometry,
    thresholds: Thresholds,
    state: Option<ArmState>,
    status: Option<ControllerStatus>,
    target_m: Option<[f64; 3]>,
    ee_trail: VecDeque<[f32; 3]>,
    target_path: VecDeque<[f32; 3]>,
    held: bool,
    aborted: bool,
    stale: bool,
    params_rev: u32,
    drops: BTreeMap<String, u64>,
    lines_ns: Option<u64>,
    series: ArmSeries,
    /// Rate meters of the arm's four topics.
    meters: [RateMeter; 4],
    /// Per link: the smallest distance of its critical points in the last status (scratch).
    link_min_m: Vec<f64>,
    /// Last `seq` logged of state, status and command: a lockstep simulator publishes a
    /// state again while it waits, and the controller answers it again.
    last_seq: [Option<u64>; 3],
}

/// Whether `seq` repeats the last one logged (and remember it).
fn repeated(last: &mut Option<u64>, seq: u64) -> bool {
    let rep = *last == Some(seq);
    *last = Some(seq);
    rep
}

/// Logs a cell's messages to a Rerun stream.
pub struct Bridge {
    rec: RecordingStream,
    params: BridgeParams,
    arms: Vec<ArmTrack>,
    sensor_obstacles: Vec<u32>,
    obstacles: Option<ObstacleSet>,
    /// The newest skeleton of each tracked person (dropped 1 s after the newest stamp).
    humans: BTreeMap<u32, Skeleton>,
    contacts: Option<Contacts>,
    /// Rates of the cell-wide topics, by topic.
    rates: BTreeMap<String, (RateMeter, SeriesId)>,
    batch: ScalarRows,
    /// The scene frames of the current batch.
    frames: Frames,
    contact_force: SeriesId,
    sensor_force: SeriesId,
    scene_ns: Option<u64>,
    pending_scene: Option<u64>,
    scene_period_ns: u64,
    /// Scene frames logged so far.
    scenes: u64,
    /// The scenario's camera is a depth camera (its PNG frames are depth).
    depth_camera: bool,
    /// Camera frames dropped, as last reported.
    camera_dropped: u64,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge").field("arms", &self.arms.len()).field("scenes", &self.scenes).finish()
    }
}

impl Bridge {
    /// A bridge for `cell` logging into `rec`: sends the blueprint and the static parts
    /// (axes, series styles) at once.
    pub fn new(rec: RecordingStream, cell: &CellView, params: BridgeParams) -> Result<Self, ViewerError> {
        params.validate()?;
        let names: Vec<String> = cell.arms.iter().map(|a| a.name.clone()).collect();
        layout::blueprint(&names, cell.camera.is_some())
            .send(&rec, rerun::blueprint::BlueprintActivation { make_active: true, make_default: true })?;
        rec.log_static(layout::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let mut batch = ScalarRows::new(protocol::ns_of_s(params.batch_period_s));
        let arms = cell
            .arms
            .iter()
            .map(|a| {
                let paths = ArmPaths::new(&a.name);
                let mut series = ArmSeries::new(&mut batch, &paths, a.model.dof());
                // Every link's distance series now, so that a link coming close for the
                // first time mid-run allocates nothing.
                for k in 0..a.model.dof() {
                    series.link(&mut batch, &paths, k);
                }
                ArmTrack {
                    paths: Arc::new(paths),
                    data: ArmData::new(&a.model),
                    geometry: ArmGeometry::new(&a.model),
                    model: a.model.clone(),
                    thresholds: a.thresholds,
                    state: None,
                    status: None,
                    target_m: None,
                    ee_trail: VecDeque::new(),
                    target_path: VecDeque::new(),
                    held: false,
                    aborted: false,
                    stale: false,
                    params_rev: 0,
                    drops: BTreeMap::new(),
                    lines_ns: None,
                    series,
                    meters: Default::default(),
                    link_min_m: vec![f64::INFINITY; a.model.dof()],
                    last_seq: [None; 3],
                }
            })
            .collect();
        let mut rates = BTreeMap::new();
        for topic in [
            protocol::cell::OBSTACLES.suffix(),
            protocol::cell::SKELETON.suffix(),
            protocol::cell::CONTACTS.suffix(),
            protocol::cell::CAMERA_IMAGE.suffix(),
            protocol::cell::CAMERA_DETECTIONS.suffix(),
        ] {
            rates.insert(topic.to_string(), (RateMeter::default(), batch.series(&layout::rate(topic), 1)));
        }
        let b = Self {
            rec,
            scene_period_ns: (1e9 / params.scene_rate_hz).round() as u64,
            params,
            arms,
            sensor_obstacles: cell.sensor_obstacles.clone(),
            obstacles: None,
            humans: BTreeMap::new(),
            contacts: None,
            rates,
            contact_force: batch.series(layout::CONTACT_FORCE, 1),
            sensor_force: batch.series(layout::SENSOR_FORCE, 1),
            batch,
            frames: Frames::default(),
            scene_ns: None,
            pending_scene: None,
            scenes: 0,
            depth_camera: cell.camera == Some(scenario::camera::CameraKind::Depth),
            camera_dropped: 0,
        };
        b.log_styles()?;
        Ok(b)
    }

    /// The Rerun stream.
    pub fn recording(&self) -> &RecordingStream {
        &self.rec
    }

    /// Scene frames logged so far.
    pub fn scenes_logged(&self) -> u64 {
        self.scenes
    }

    /// Change the distances of arm `arm` (after a parameter change).
    pub fn set_thresholds(&mut self, arm: usize, t: Thresholds) -> Result<(), ViewerError> {
        self.arm(arm)?.thresholds = t;
        Ok(())
    }

    fn log_styles(&self) -> Result<(), ViewerError> {
        let rec = &self.rec;
        for a in &self.arms {
            let n = a.model.dof();
            let joint_names: Vec<String> = a.model.joints.iter().map(|j| j.name.clone()).collect();
            for path in [a.paths.q_fraction.as_str(), a.paths.qd_fraction.as_str()] {
                rec.log_static(path, &SeriesLines::new().with_names(joint_names.clone()))?;
            }
            rec.log_static(
                a.paths.q_target.as_str(),
                &SeriesLines::new().with_names(joint_names.iter().map(|n| format!("{n} target"))),
            )?;
            for path in [a.paths.q_limits.as_str(), a.paths.qd_limits.as_str()] {
                rec.log_static(
                    path,
                    &SeriesLines::new().with_names(["lower limit", "upper limit"]).with_colors([RED, RED]),
                )?;
            }
            rec.log_static(a.paths.tau.as_str(), &SeriesLines::new().with_names(joint_names.clone()))?;
            rec.log_static(
                a.paths.command.as_str(),
                &SeriesLines::new().with_names((0..n).map(|k| format!("command {k}"))),
            )?;
            rec.log_static(a.paths.d_m.as_str(), &SeriesLines::new().with_names(["d_m"]).with_colors([ORANGE]))?;
            rec.log_static(a.paths.d_b.as_str(), &SeriesLines::new().with_names(["d_b"]).with_colors([RED]))?;
        }
        Ok(())
    }

    fn arm(&mut self, arm: usize) -> Result<&mut ArmTrack, ViewerError> {
        let n = self.arms.len();
        self.arms.get_mut(arm).ok_or_else(|| ViewerError::Mismatch(format!("arm {arm} not in the cell ({n} arms)")))
    }

    fn at(&self, stamp_ns: u64) {
        self.rec.set_time(TIMELINE, std::time::Duration::from_nanos(stamp_ns));
    }

    /// A message of cell-wide `topic`: its rate, once per second of stamp time.
    fn rate(&mut self, topic: &str, stamp_ns: u64) -> Result<(), ViewerError> {
        if !self.rates.contains_key(topic) {
            let id = self.batch.series(&layout::rate(topic), 1);
            self.rates.insert(topic.to_string(), (RateMeter::default(), id));
        }
        let Some((meter, id)) = self.rates.get_mut(topic) else { return Ok(()) };
        if let Some(hz) = meter.tick(stamp_ns) {
            self.batch.push1(*id, stamp_ns, hz)?;
        }
        Ok(())
    }

    /// A message of arm `arm`'s topic `k` (state, status, command, target): its rate.
    fn arm_rate(&mut self, arm: usize, k: usize, stamp_ns: u64) -> Result<(), ViewerError> {
        let a = &mut self.arms[arm];
        if let Some(hz) = a.meters[k].tick(stamp_ns) {
            self.batch.push1(a.series.rates[k], stamp_ns, hz)?;
        }
        Ok(())
    }

    /// Before the rows of a message stamped `stamp_ns`: send the buffered rows when their
    /// batch is complete.
    fn batch_due(&mut self, stamp_ns: u64) -> Result<(), ViewerError> {
        if self.batch.due(stamp_ns) { self.send_batch() } else { Ok(()) }
    }

    /// Send the scalars and scene frames buffered.
    fn send_batch(&mut self) -> Result<(), ViewerError> {
        self.frames.send(&self.rec)?;
        self.batch.send(&self.rec)
    }

    /// Batches of scalars sent so far.
    pub fn batches_sent(&self) -> u64 {
        self.batch.sent()
    }

    /// A line of the event log at `stamp_ns`.
    pub fn event(&mut self, stamp_ns: u64, level: &str, text: &str) -> Result<(), ViewerError> {
        self.at(stamp_ns);
        self.rec.log(layout::EVENTS, &TextLog::new(text).with_level(level))?;
        Ok(())
    }

    /// Bad messages seen on `topic` (cumulative `count`), e.g. by the bridge's own
    /// subscriptions: plotted, and an event when the count grows.
    pub fn drops(&mut self, stamp_ns: u64, topic: &str, count: u64, reason: &str) -> Result<(), ViewerError> {
        self.batch_due(stamp_ns)?;
        let id = self.batch.series(&layout::dropped(topic), 1);
        self.batch.push1(id, stamp_ns, count as f64)?;
        self.event(
            stamp_ns,
            rerun::TextLogLevel::WARN,
            &format!("bad message on {topic} (dropped, {count} so far): {reason}"),
        )
    }

    /// The state of arm `arm`: joint plots at the full rate, the scene when it is due.
    pub fn state(&mut self, arm: usize, msg: &ArmState) -> Result<(), ViewerError> {
        let a = self.arm(arm)?;
        if repeated(&mut a.last_seq[0], msg.seq) {
            return Ok(());
        }
        let n = a.model.dof();
        if msg.q_rad.len() != n || msg.qd_rad_s.len() != n {
            return Err(ViewerError::Mismatch(format!(
                "state of arm {} has {} joints, the model {n}",
                a.paths.links,
                msg.q_rad.len()
            )));
        }
        self.batch_due(msg.stamp_ns)?;
        let a = &mut self.arms[arm];
        let held_changed = msg.held != a.held;
        a.held = msg.held;
        copy::keep(&mut a.state, msg);
        let joints = &a.model.joints;
        let fq = joints.iter().zip(&msg.q_rad).map(|(j, q)| {
            let l = &j.limits;
            let (mid, half) = (0.5 * (l.q_max_rad + l.q_min_rad), 0.5 * (l.q_max_rad - l.q_min_rad));
            if half > 0.0 { (q - mid) / half } else { 0.0 }
        });
        self.batch.push(a.series.q_fraction, msg.stamp_ns, fq)?;
        let fqd = joints.iter().zip(&msg.qd_rad_s).map(|(j, qd)| {
            let m = j.limits.qd_max_rad_s;
            if m > 0.0 { qd / m } else { 0.0 }
        });
        self.batch.push(a.series.qd_fraction, msg.stamp_ns, fqd)?;
        if msg.tau_nm.len() == n {
            self.batch.push(a.series.tau, msg.stamp_ns, msg.tau_nm.iter().copied())?;
        }
        if held_changed {
            let paths = Arc::clone(&a.paths);
            let (level, text) = if msg.held {
                (
                    rerun::TextLogLevel::WARN,
                    format!("{}: no command for 3 periods, the simulator holds the arm", paths.plots),
                )
            } else {
                (rerun::TextLogLevel::INFO, format!("{}: commands back, the arm resumes", paths.plots))
            };
            self.event(msg.stamp_ns, level, &text)?;
        }
        self.arm_rate(arm, 0, msg.stamp_ns)?;
        self.maybe_scene(msg.stamp_ns)
    }

    /// A scene is due every scene period of state time; it is drawn once every arm's state
    /// has reached that time (so the arms are drawn at the same instant), or a period later
    /// when an arm stays silent.
    fn maybe_scene(&mut self, stamp_ns: u64) -> Result<(), ViewerError> {
        let period = self.scene_period_ns;
        if self.pending_scene.is_none() && self.scene_ns.is_none_or(|s| stamp_ns < s || stamp_ns - s >= period) {
            self.scene_ns = Some(stamp_ns);
            self.pending_scene = Some(stamp_ns);
        }
        if let Some(p) = self.pending_scene {
            let all = self.arms.iter().all(|a| a.state.as_ref().is_some_and(|s| s.stamp_ns >= p));
            if all || stamp_ns >= p + period || stamp_ns < p {
                self.pending_scene = None;
                self.scene(p)?;
            }
        }
        Ok(())
    }

    /// The command answering a state of arm `arm`.
    pub fn command(&mut self, arm: usize, msg: &ArmCommand) -> Result<(), ViewerError> {
        let a = self.arm(arm)?;
        if repeated(&mut a.last_seq[2], msg.seq) {
            return Ok(());
        }
        self.batch_due(msg.stamp_ns)?;
        let id = self.arms[arm].series.command;
        self.batch.push(id, msg.stamp_ns, msg.values.iter().copied())?;
        self.arm_rate(arm, 2, msg.stamp_ns)
    }

    /// The task target of arm `arm` (Cartesian targets are drawn; joint targets plotted by
    /// the tracking error only).
    pub fn target(&mut self, arm: usize, msg: &TaskTargetMsg) -> Result<(), ViewerError> {
        let a = self.arm(arm)?;
        a.target_m = match &msg.target {
            TargetKind::Cartesian { x_m, .. } => Some(*x_m),
            _ => None,
        };
        let id = a.series.q_target;
        if let TargetKind::Joint { q_rad, .. } = &msg.target
            && q_rad.len() == a.model.dof()
        {
            // The same scale as the measured q/fraction: desired against actual.
            self.batch_due(msg.stamp_ns)?;
            let a = &self.arms[arm];
            let fq = a.model.joints.iter().zip(q_rad).map(|(j, q)| {
                let (mid, half) =
                    (0.5 * (j.limits.q_max_rad + j.limits.q_min_rad), 0.5 * (j.limits.q_max_rad - j.limits.q_min_rad));
                if half > 0.0 { (q - mid) / half } else { 0.0 }
            });
            self.batch.push(id, msg.stamp_ns, fq)?;
        }
        self.arm_rate(arm, 3, msg.stamp_ns)
    }

    /// Obstacles (drawn with the next scene).
    pub fn obstacles(&mut self, msg: &ObstacleSet) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.batch_due(stamp)?;
        copy::keep(&mut self.obstacles, msg);
        self.rate(protocol::cell::OBSTACLES.suffix(), stamp)
    }

    /// A person's skeleton (drawn with the next scene; a person not seen for 1 s goes).
    pub fn skeleton(&mut self, msg: &Skeleton) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.batch_due(stamp)?;
        match self.humans.get_mut(&msg.person_id) {
            Some(h) => copy::Reuse::copy_from(h, msg),
            None => {
                self.humans.insert(msg.person_id, msg.clone());
            }
        }
        self.humans.retain(|_, h| h.stamp_ns.saturating_add(1_000_000_000) >= stamp);
        self.rate(protocol::cell::SKELETON.suffix(), stamp)
    }

    /// True contacts and the force sensor: force plots at the full rate.
    pub fn contacts(&mut self, msg: &Contacts) -> Result<(), ViewerError> {
        if self.contacts.as_ref().is_some_and(|c| c.stamp_ns == msg.stamp_ns) {
            // Published again by a waiting lockstep simulator.
            return Ok(());
        }
        self.batch_due(msg.stamp_ns)?;
        let total: f64 = msg.contacts.iter().map(|c| Vector3::from(c.force_n).norm()).sum();
        self.batch.push1(self.contact_force, msg.stamp_ns, total)?;
        self.batch.push1(self.sensor_force, msg.stamp_ns, Vector3::from(msg.sensor_force_n).norm())?;
        copy::keep(&mut self.contacts, msg);
        self.rate(protocol::cell::CONTACTS.suffix(), msg.stamp_ns)
    }

    /// Send the buffered scalars and flush everything logged so far to the sinks
    /// (blocking).
    pub fn flush(&mut self) -> Result<(), ViewerError> {
        self.send_batch()?;
        self.rec.flush_blocking().map_err(|e| ViewerError::Rerun(e.to_string()))
    }
}

impl Drop for Bridge {
    /// The scalars still buffered go out with the recording (a bridge dropped without
    /// [`Bridge::flush`] loses none).
    fn drop(&mut self) {
        if let Err(e) = self.send_batch() {
            tracing::warn!("viewer: sending the last scalars: {e}");
        }
    }
}
