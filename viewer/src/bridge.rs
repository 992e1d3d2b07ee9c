//! The bridge proper: messages in, Rerun archetypes out (see the crate docs for what goes
//! where).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::Vector3;
use protocol::{
    ArmCommand, ArmState, Contacts, ControllerStatus, Method, ObstacleSet, Skeleton, TargetKind, TaskTargetMsg,
};
use rerun::{RecordingStream, Scalars, SeriesLines, TextLog};
use sim::distance::ArmGeometry;
use sim::{ArmData, ArmModel};

use crate::layout::{self, ArmPaths};
use crate::{TIMELINE, ViewerError};

mod camera;
mod config;
mod palette;
mod rate;
mod scene;

pub use config::{ArmView, BridgeParams, CellView, Thresholds};
use palette::{ORANGE, RED, a3, v3};
use rate::RateMeter;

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
    rates: BTreeMap<String, RateMeter>,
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
        let arms = cell
            .arms
            .iter()
            .map(|a| ArmTrack {
                paths: Arc::new(ArmPaths::new(&a.name)),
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
                last_seq: [None; 3],
            })
            .collect();
        let b = Self {
            rec,
            scene_period_ns: (1e9 / params.scene_rate_hz).round() as u64,
            params,
            arms,
            sensor_obstacles: cell.sensor_obstacles.clone(),
            obstacles: None,
            humans: BTreeMap::new(),
            contacts: None,
            rates: BTreeMap::new(),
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

    fn rate(&mut self, topic: &str, stamp_ns: u64) -> Result<(), ViewerError> {
        if !self.rates.contains_key(topic) {
            self.rates.insert(topic.to_string(), RateMeter::default());
        }
        let Some(meter) = self.rates.get_mut(topic) else { return Ok(()) };
        if let Some(hz) = meter.tick(stamp_ns) {
            self.rec.log(layout::rate(topic), &Scalars::single(hz))?;
        }
        Ok(())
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
        self.at(stamp_ns);
        self.rec.log(layout::dropped(topic), &Scalars::single(count as f64))?;
        self.event(
            stamp_ns,
            rerun::TextLogLevel::WARN,
            &format!("bad message on {topic} (dropped, {count} so far): {reason}"),
        )
    }

    /// The state of arm `arm`: joint plots at the full rate, the scene when it is due.
    pub fn state(&mut self, arm: usize, msg: &ArmState) -> Result<(), ViewerError> {
        let params_trail = self.params.trail_points;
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
        let mut fq = Vec::with_capacity(n);
        let mut fqd = Vec::with_capacity(n);
        for (k, j) in a.model.joints.iter().enumerate() {
            let l = &j.limits;
            let mid = 0.5 * (l.q_max_rad + l.q_min_rad);
            let half = 0.5 * (l.q_max_rad - l.q_min_rad);
            fq.push(if half > 0.0 { (msg.q_rad[k] - mid) / half } else { 0.0 });
            fqd.push(if l.qd_max_rad_s > 0.0 { msg.qd_rad_s[k] / l.qd_max_rad_s } else { 0.0 });
        }
        let held_changed = msg.held != a.held;
        a.held = msg.held;
        a.model.forward_kinematics(&mut a.data, &msg.q_rad);
        a.geometry.update(&a.data);
        let ee = v3(&a.data.ee_pose.p);
        a.ee_trail.push_back(ee);
        while a.ee_trail.len() > params_trail.max(1) {
            a.ee_trail.pop_front();
        }
        if let Some(t) = a.target_m {
            a.target_path.push_back(a3(&t));
            while a.target_path.len() > params_trail.max(1) {
                a.target_path.pop_front();
            }
        }
        let paths = Arc::clone(&a.paths);
        a.state = Some(msg.clone());
        self.at(msg.stamp_ns);
        self.rec.log(paths.q_fraction.as_str(), &Scalars::new(fq))?;
        self.rec.log(paths.qd_fraction.as_str(), &Scalars::new(fqd))?;
        if msg.tau_nm.len() == n {
            self.rec.log(paths.tau.as_str(), &Scalars::new(msg.tau_nm.iter().copied()))?;
        }
        if held_changed {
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
        self.rate(&paths.topics[0], msg.stamp_ns)?;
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

    /// The status of arm `arm`'s controller.
    pub fn status(&mut self, arm: usize, msg: &ControllerStatus) -> Result<(), ViewerError> {
        let scene_period = self.scene_period_ns;
        let a = self.arm(arm)?;
        if repeated(&mut a.last_seq[1], msg.seq) {
            return Ok(());
        }
        let paths = Arc::clone(&a.paths);
        let th = a.thresholds;
        let mut events: Vec<(&str, String)> = Vec::new();
        if msg.aborted && !a.aborted {
            events.push((
                rerun::TextLogLevel::ERROR,
                format!("{}: task aborted ({}), only avoidance acts", paths.plots, msg.method),
            ));
        }
        if msg.stale_perception != a.stale {
            events.push(if msg.stale_perception {
                (
                    rerun::TextLogLevel::WARN,
                    format!("{}: perception is stale: task stopped, avoidance goes on", paths.plots),
                )
            } else {
                (rerun::TextLogLevel::INFO, format!("{}: perception fresh again: task resumed", paths.plots))
            });
        }
        if msg.params_rev != a.params_rev {
            events.push((
                rerun::TextLogLevel::INFO,
                format!("{}: parameters changed (revision {}, method {})", paths.plots, msg.params_rev, msg.method),
            ));
        }
        let mut grown = Vec::new();
        for d in &msg.dropped {
            let before = a.drops.insert(d.topic.clone(), d.count).unwrap_or(0);
            if d.count > before {
                grown.push(d.clone());
            }
        }
        a.aborted = msg.aborted;
        a.stale = msg.stale_perception;
        a.params_rev = msg.params_rev;
        let lines_due = a.lines_ns.is_none_or(|s| msg.stamp_ns < s || msg.stamp_ns - s >= scene_period);
        if lines_due {
            a.lines_ns = Some(msg.stamp_ns);
        }
        a.status = Some(msg.clone());
        // Per link: the smallest distance of its critical points.
        let mut per_link: BTreeMap<u16, f64> = BTreeMap::new();
        let (mut act, mut alpha_h) = (0.0f64, 0.0f64);
        for c in &msg.critical {
            let e = per_link.entry(c.link).or_insert(f64::INFINITY);
            *e = e.min(c.distance_m);
            act = act.max(c.activation);
            alpha_h = alpha_h.max(c.alpha_h);
        }
        self.at(msg.stamp_ns);
        let rec = &self.rec;
        for (link, d) in &per_link {
            rec.log(format!("{}/link_{link}", paths.distance), &Scalars::single(*d))?;
        }
        if lines_due {
            rec.log(paths.d_m.as_str(), &Scalars::single(th.d_m_m))?;
            rec.log(paths.d_b.as_str(), &Scalars::single(th.d_b_m))?;
            rec.log(paths.q_limits.as_str(), &Scalars::new([-1.0, 1.0]))?;
            rec.log(paths.qd_limits.as_str(), &Scalars::new([-1.0, 1.0]))?;
        }
        rec.log(paths.tracking_error.as_str(), &Scalars::single(msg.tracking_error))?;
        let gain = match msg.method {
            Method::Ex | Method::Ap => Some("alpha_v"),
            Method::Pt => Some("lambda"),
            Method::Vf => Some("alpha_f"),
            Method::Tf => Some("alpha_t"),
            Method::Cf => None,
        };
        if let Some(g) = gain {
            rec.log(format!("{}/{g}", paths.activation), &Scalars::single(act))?;
        }
        if msg.method == Method::Ex {
            rec.log(format!("{}/alpha_h", paths.activation), &Scalars::single(alpha_h))?;
        }
        rec.log(paths.compute_time.as_str(), &Scalars::single(msg.compute_time_ns as f64 / 1e3))?;
        for d in &grown {
            self.drops(msg.stamp_ns, &d.topic, d.count, &d.last_reason)?;
        }
        for (level, text) in events {
            self.event(msg.stamp_ns, level, &text)?;
        }
        self.rate(&paths.topics[1], msg.stamp_ns)
    }

    /// The command answering a state of arm `arm`.
    pub fn command(&mut self, arm: usize, msg: &ArmCommand) -> Result<(), ViewerError> {
        let a = self.arm(arm)?;
        if repeated(&mut a.last_seq[2], msg.seq) {
            return Ok(());
        }
        let paths = Arc::clone(&a.paths);
        self.at(msg.stamp_ns);
        self.rec.log(paths.command.as_str(), &Scalars::new(msg.values.iter().copied()))?;
        self.rate(&paths.topics[2], msg.stamp_ns)
    }

    /// The task target of arm `arm` (Cartesian targets are drawn; joint targets plotted by
    /// the tracking error only).
    pub fn target(&mut self, arm: usize, msg: &TaskTargetMsg) -> Result<(), ViewerError> {
        let a = self.arm(arm)?;
        a.target_m = match &msg.target {
            TargetKind::Cartesian { x_m, .. } => Some(*x_m),
            _ => None,
        };
        let paths = Arc::clone(&a.paths);
        if let TargetKind::Joint { q_rad, .. } = &msg.target
            && q_rad.len() == a.model.dof()
        {
            // The same scale as the measured q/fraction: desired against actual.
            let fq: Vec<f64> = a
                .model
                .joints
                .iter()
                .zip(q_rad)
                .map(|(j, q)| {
                    let (mid, half) = (
                        0.5 * (j.limits.q_max_rad + j.limits.q_min_rad),
                        0.5 * (j.limits.q_max_rad - j.limits.q_min_rad),
                    );
                    if half > 0.0 { (q - mid) / half } else { 0.0 }
                })
                .collect();
            self.at(msg.stamp_ns);
            self.rec.log(paths.q_target.as_str(), &Scalars::new(fq))?;
        }
        self.rate(&paths.topics[3], msg.stamp_ns)
    }

    /// Obstacles (drawn with the next scene).
    pub fn obstacles(&mut self, msg: &ObstacleSet) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.obstacles = Some(msg.clone());
        self.rate("perception/obstacles", stamp)
    }

    /// A person's skeleton (drawn with the next scene; a person not seen for 1 s goes).
    pub fn skeleton(&mut self, msg: &Skeleton) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.humans.insert(msg.person_id, msg.clone());
        self.humans.retain(|_, h| h.stamp_ns.saturating_add(1_000_000_000) >= stamp);
        self.rate("perception/skeleton", stamp)
    }

    /// True contacts and the force sensor: force plots at the full rate.
    pub fn contacts(&mut self, msg: &Contacts) -> Result<(), ViewerError> {
        if self.contacts.as_ref().is_some_and(|c| c.stamp_ns == msg.stamp_ns) {
            // Published again by a waiting lockstep simulator.
            return Ok(());
        }
        self.at(msg.stamp_ns);
        let total: f64 = msg.contacts.iter().map(|c| Vector3::from(c.force_n).norm()).sum();
        self.rec.log(layout::CONTACT_FORCE, &Scalars::single(total))?;
        self.rec.log(layout::SENSOR_FORCE, &Scalars::single(Vector3::from(msg.sensor_force_n).norm()))?;
        self.contacts = Some(msg.clone());
        self.rate("sim/contacts", msg.stamp_ns)
    }

    /// Flush everything logged so far to the sinks (blocking).
    pub fn flush(&self) -> Result<(), ViewerError> {
        self.rec.flush_blocking().map_err(|e| ViewerError::Rerun(e.to_string()))
    }
}
