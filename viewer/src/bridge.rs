//! The bridge proper: messages in, Rerun archetypes out (see the crate docs for what goes
//! where).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use protocol::{
    ArmCommand, ArmState, Contacts, ControllerStatus, HumanPose, ObstacleSet, ShapeMsg, TargetKind, TaskTargetMsg,
};
use rerun::{
    Arrows3D, Boxes3D, Capsules3D, Color, Ellipsoids3D, LineStrips3D, Points3D, RecordingStream, Scalars, SeriesLines,
    TextLog,
};
use serde::{Deserialize, Serialize};
use sim::distance::ArmGeometry;
use sim::{ArmData, ArmModel};

use crate::layout::{self, ArmPaths};
use crate::{TIMELINE, ViewerError};

/// Distances of a controller that colour the obstacles and draw the lines of the distance
/// plot (m): the influence distance `d_i`, the critical distance `d_m`, the blocking
/// distance `d_b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Influence distance `d_i` (m).
    pub d_i_m: f64,
    /// Critical distance `d_m` (m).
    pub d_m_m: f64,
    /// Blocking distance `d_b` (m).
    pub d_b_m: f64,
}

/// One arm of the cell as the bridge draws it.
#[derive(Debug, Clone)]
pub struct ArmView {
    /// Key chunk of the arm (`veer/<cell>/arm/<name>/…`).
    pub name: String,
    /// Its model, base pose included.
    pub model: ArmModel,
    /// Its controller's distances.
    pub thresholds: Thresholds,
}

/// The cell as the bridge draws it.
#[derive(Debug, Clone)]
pub struct CellView {
    /// The arms, in the cell's order.
    pub arms: Vec<ArmView>,
    /// Ids of the obstacles standing on the force sensor (the rod): the sensor reading is
    /// drawn at them.
    pub sensor_obstacles: Vec<u32>,
}

/// Tunables of the bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeParams {
    /// Rate of the 3D scene (Hz of simulated time). Scalars go at the full message rate.
    /// Default 50.
    pub scene_rate_hz: f64,
    /// Points kept in each end-effector trail and target path. Default 1000.
    pub trail_points: usize,
    /// Arrow length per newton of the force arrows (m/N). Default 0.002.
    pub force_scale_m_per_n: f64,
    /// Longest force arrow (m): larger forces are drawn at this length (their labels give
    /// the value). Default 0.4.
    pub max_arrow_m: f64,
    /// Length of the joint-frame axes (m). Default 0.05.
    pub frame_axis_m: f64,
}

impl Default for BridgeParams {
    fn default() -> Self {
        Self {
            scene_rate_hz: 50.0,
            trail_points: 1000,
            force_scale_m_per_n: 0.002,
            max_arrow_m: 0.4,
            frame_axis_m: 0.05,
        }
    }
}

impl BridgeParams {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), ViewerError> {
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok { Ok(()) } else { Err(ViewerError::Param { name, value, expected }) }
        };
        let r = self.scene_rate_hz;
        check("scene_rate_hz", r, r.is_finite() && r > 0.0 && r <= 10_000.0, "finite, above 0, at most 10000")?;
        let n = self.trail_points as f64;
        check("trail_points", n, self.trail_points <= 1_000_000, "at most 1000000")?;
        for (name, v) in [
            ("force_scale_m_per_n", self.force_scale_m_per_n),
            ("max_arrow_m", self.max_arrow_m),
            ("frame_axis_m", self.frame_axis_m),
        ] {
            check(name, v, v.is_finite() && v > 0.0, "finite and > 0")?;
        }
        Ok(())
    }
}

/// An opaque colour, usable in constants.
const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color(rerun::datatypes::Rgba32::from_unmultiplied_rgba(r, g, b, 255))
}

const GREY: Color = rgb(150, 150, 150);
const YELLOW: Color = rgb(230, 210, 60);
const ORANGE: Color = rgb(240, 140, 30);
const RED: Color = rgb(230, 40, 40);
const ARM_COLORS: [Color; 4] = [rgb(90, 140, 230), rgb(120, 190, 120), rgb(190, 120, 200), rgb(200, 170, 100)];

/// Green (0) to red (1) for an activation.
fn activation_color(a: f64) -> Color {
    let a = a.clamp(0.0, 1.0);
    rgb((60.0 + 180.0 * a) as u8, (200.0 - 160.0 * a) as u8, 60)
}

fn v3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn a3(v: &[f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// Counts messages per second of simulated time.
#[derive(Debug, Default)]
struct RateMeter {
    window_start_ns: Option<u64>,
    count: u64,
}

impl RateMeter {
    /// A message stamped `stamp_ns`; the rate when a full second closed.
    fn tick(&mut self, stamp_ns: u64) -> Option<f64> {
        let start = *self.window_start_ns.get_or_insert(stamp_ns);
        if stamp_ns < start {
            // Time went back (a restarted simulator): start over.
            self.window_start_ns = Some(stamp_ns);
            self.count = 1;
            return None;
        }
        self.count += 1;
        let span_ns = stamp_ns - start;
        if span_ns >= 1_000_000_000 {
            let hz = (self.count - 1) as f64 / (span_ns as f64 / 1e9);
            self.window_start_ns = Some(stamp_ns);
            self.count = 1;
            Some(hz)
        } else {
            None
        }
    }
}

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
    human: Option<HumanPose>,
    contacts: Option<Contacts>,
    rates: BTreeMap<String, RateMeter>,
    scene_ns: Option<u64>,
    pending_scene: Option<u64>,
    scene_period_ns: u64,
    /// Scene frames logged so far.
    scenes: u64,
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
        layout::blueprint(&names)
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
            human: None,
            contacts: None,
            rates: BTreeMap::new(),
            scene_ns: None,
            pending_scene: None,
            scenes: 0,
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
        let gain = match msg.method.as_str() {
            "EX" | "AP" => Some("alpha_v"),
            "PT" => Some("lambda"),
            "VF" => Some("alpha_f"),
            "TF" => Some("alpha_t"),
            _ => None,
        };
        if let Some(g) = gain {
            rec.log(format!("{}/{g}", paths.activation), &Scalars::single(act))?;
        }
        if msg.method == "EX" {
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
        self.rate(&paths.topics[3], msg.stamp_ns)
    }

    /// Obstacles (drawn with the next scene).
    pub fn obstacles(&mut self, msg: &ObstacleSet) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.obstacles = Some(msg.clone());
        self.rate("perception/obstacles", stamp)
    }

    /// A human pose (drawn with the next scene).
    pub fn human(&mut self, msg: &HumanPose) -> Result<(), ViewerError> {
        let stamp = msg.stamp_ns;
        self.human = Some(msg.clone());
        self.rate("perception/human", stamp)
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

    fn arrow(&self, f: &Vector3<f64>) -> [f32; 3] {
        let len = f.norm() * self.params.force_scale_m_per_n;
        if len <= self.params.max_arrow_m || len == 0.0 {
            v3(&(f * self.params.force_scale_m_per_n))
        } else {
            v3(&(f * (self.params.max_arrow_m / f.norm())))
        }
    }

    /// The nearest any arm came to obstacle `id` in the latest statuses, with that arm's
    /// thresholds.
    fn obstacle_color(&self, id: u32) -> Color {
        let mut best: Option<(f64, Thresholds)> = None;
        for a in &self.arms {
            if let Some(s) = &a.status {
                for c in s.critical.iter().filter(|c| c.other == id) {
                    if best.is_none_or(|(d, _)| c.distance_m < d) {
                        best = Some((c.distance_m, a.thresholds));
                    }
                }
            }
        }
        match best {
            Some((d, t)) if d < t.d_b_m => RED,
            Some((d, t)) if d < t.d_m_m => ORANGE,
            Some((d, t)) if d < t.d_i_m => YELLOW,
            _ => GREY,
        }
    }

    fn scene(&mut self, stamp_ns: u64) -> Result<(), ViewerError> {
        self.at(stamp_ns);
        self.scenes += 1;
        for (i, a) in self.arms.iter().enumerate() {
            if a.state.is_some() {
                self.arm_scene(i, a)?;
            }
        }
        self.obstacle_scene()?;
        self.human_scene()?;
        self.contact_scene()
    }

    fn arm_scene(&self, i: usize, a: &ArmTrack) -> Result<(), ViewerError> {
        let rec = &self.rec;
        let base = ARM_COLORS[i % ARM_COLORS.len()];
        // Links, tinted by the activation of their critical points.
        let caps = a.geometry.capsules();
        let mut link_act: BTreeMap<usize, f64> = BTreeMap::new();
        if let Some(s) = &a.status {
            for c in &s.critical {
                let e = link_act.entry(c.link as usize).or_insert(0.0);
                *e = e.max(c.activation);
            }
        }
        let colors: Vec<Color> = caps
            .iter()
            .map(|c| match link_act.get(&c.0) {
                Some(&act) if act > 0.0 => activation_color(act),
                _ => base,
            })
            .collect();
        rec.log(
            a.paths.links.as_str(),
            &Capsules3D::from_endpoints_and_radii(
                caps.iter().map(|c| v3(&c.1)),
                caps.iter().map(|c| v3(&c.2)),
                caps.iter().map(|c| c.3 as f32),
            )
            .with_colors(colors),
        )?;
        // Joint frames as axis triads (x red, y green, z blue).
        let l = self.params.frame_axis_m;
        let mut origins = Vec::new();
        let mut vectors = Vec::new();
        let mut frame_colors = Vec::new();
        for pose in a.data.link_pose.iter().take(a.model.dof()) {
            for (k, c) in [RED, rgb(40, 200, 40), rgb(40, 80, 230)].into_iter().enumerate() {
                origins.push(v3(&pose.p));
                vectors.push(v3(&(pose.r.column(k).into_owned() * l)));
                frame_colors.push(c);
            }
        }
        rec.log(
            a.paths.joints.as_str(),
            &Arrows3D::from_vectors(vectors).with_origins(origins).with_colors(frame_colors),
        )?;
        rec.log(a.paths.ee.as_str(), &Points3D::new([v3(&a.data.ee_pose.p)]).with_radii([0.012]).with_colors([base]))?;
        if a.ee_trail.len() >= 2 {
            rec.log(
                a.paths.ee_trail.as_str(),
                &LineStrips3D::new([a.ee_trail.iter().copied().collect::<Vec<_>>()]).with_colors([base]),
            )?;
        }
        if let Some(t) = &a.target_m {
            rec.log(a.paths.target.as_str(), &Points3D::new([a3(t)]).with_radii([0.01]).with_colors([RED]))?;
        }
        if a.target_path.len() >= 2 {
            rec.log(
                a.paths.target_path.as_str(),
                &LineStrips3D::new([a.target_path.iter().copied().collect::<Vec<_>>()]).with_colors([rgb(230, 90, 90)]),
            )?;
        }
        // Critical points: distance vectors and virtual forces, coloured by activation (none
        // before the first status).
        let none = ControllerStatus {
            version: protocol::SCHEMA_VERSION,
            seq: 0,
            stamp_ns: 0,
            method: String::new(),
            params_rev: 0,
            critical: Vec::new(),
            min_distance_m: f64::MAX,
            tracking_error: 0.0,
            aborted: false,
            stale_perception: false,
            compute_time_ns: 0,
            dropped: Vec::new(),
        };
        {
            let s = a.status.as_ref().unwrap_or(&none);
            let from: Vec<[f32; 3]> = s.critical.iter().map(|c| a3(&c.point_robot_m)).collect();
            let d: Vec<[f32; 3]> = s
                .critical
                .iter()
                .map(|c| {
                    let v = Vector3::from(c.point_other_m) - Vector3::from(c.point_robot_m);
                    v3(&v)
                })
                .collect();
            let cols: Vec<Color> = s.critical.iter().map(|c| activation_color(c.activation)).collect();
            rec.log(a.paths.critical.as_str(), &Arrows3D::from_vectors(d).with_origins(from).with_colors(cols))?;
            let forced: Vec<_> = s.critical.iter().filter(|c| Vector3::from(c.virtual_force_n).norm() > 0.0).collect();
            rec.log(
                a.paths.virtual_forces.as_str(),
                &Arrows3D::from_vectors(forced.iter().map(|c| self.arrow(&Vector3::from(c.virtual_force_n))))
                    .with_origins(forced.iter().map(|c| a3(&c.point_robot_m)))
                    .with_colors(forced.iter().map(|c| activation_color(c.activation)))
                    .with_labels(forced.iter().map(|c| format!("{:.0} N", Vector3::from(c.virtual_force_n).norm()))),
            )?;
        }
        // Bumpers: a pad on each side of every link, lit when switched.
        if let Some(st) = &a.state
            && !st.bumpers.is_empty()
        {
            let mut pads = Vec::new();
            let mut cols = Vec::new();
            for (link, sides) in st.bumpers.iter().enumerate() {
                let Some(cap) = caps.iter().find(|c| c.0 == link) else { continue };
                let mid = 0.5 * (cap.1 + cap.2);
                let left = Vector3::z().cross(&(cap.2 - cap.1));
                let left = if left.norm() > 1e-9 { left.normalize() } else { Vector3::x() };
                for (side, sign) in [(0usize, 1.0), (1, -1.0)] {
                    pads.push(v3(&(mid + left * (sign * cap.3))));
                    cols.push(if sides[side] { rgb(255, 230, 0) } else { rgb(70, 70, 70) });
                }
            }
            rec.log(a.paths.bumpers.as_str(), &Points3D::new(pads).with_radii([0.01]).with_colors(cols))?;
        }
        Ok(())
    }

    fn obstacle_scene(&self) -> Result<(), ViewerError> {
        let Some(set) = &self.obstacles else { return Ok(()) };
        let rec = &self.rec;
        let (mut sph_c, mut sph_r, mut sph_col) = (Vec::new(), Vec::new(), Vec::new());
        let (mut cap_a, mut cap_b, mut cap_r, mut cap_col) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut box_c, mut box_h, mut box_q, mut box_col) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut hull_p, mut hull_col) = (Vec::new(), Vec::new());
        for o in &set.obstacles {
            let color = self.obstacle_color(o.id);
            let p = Vector3::from(o.position_m);
            let [x, y, z, w] = o.orientation_xyzw;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let r: Matrix3<f64> = *Rotation3::from(q).matrix();
            match &o.shape {
                ShapeMsg::Sphere { radius_m } => {
                    sph_c.push(v3(&p));
                    sph_r.push([*radius_m as f32; 3]);
                    sph_col.push(color);
                }
                ShapeMsg::Capsule { half_length_m, radius_m } => {
                    let axis = r.column(2) * *half_length_m;
                    cap_a.push(v3(&(p - axis)));
                    cap_b.push(v3(&(p + axis)));
                    cap_r.push(*radius_m as f32);
                    cap_col.push(color);
                }
                ShapeMsg::Box { half_extents_m } => {
                    box_c.push(v3(&p));
                    box_h.push(a3(half_extents_m));
                    let qc = q.coords;
                    box_q.push(rerun::Quaternion::from_xyzw([qc.x as f32, qc.y as f32, qc.z as f32, qc.w as f32]));
                    box_col.push(color);
                }
                ShapeMsg::Hull { points_m } => {
                    for v in points_m {
                        hull_p.push(v3(&(p + r * Vector3::from(*v))));
                        hull_col.push(color);
                    }
                }
            }
        }
        rec.log(
            layout::obstacles("spheres"),
            &Ellipsoids3D::from_centers_and_half_sizes(sph_c, sph_r)
                .with_colors(sph_col)
                .with_fill_mode(rerun::FillMode::Solid),
        )?;
        rec.log(
            layout::obstacles("capsules"),
            &Capsules3D::from_endpoints_and_radii(cap_a, cap_b, cap_r).with_colors(cap_col),
        )?;
        rec.log(
            layout::obstacles("boxes"),
            &Boxes3D::from_centers_and_half_sizes(box_c, box_h)
                .with_quaternions(box_q)
                .with_colors(box_col)
                .with_fill_mode(rerun::FillMode::Solid),
        )?;
        rec.log(layout::obstacles("hulls"), &Points3D::new(hull_p).with_radii([0.006]).with_colors(hull_col))?;
        Ok(())
    }

    fn human_scene(&self) -> Result<(), ViewerError> {
        let Some(h) = &self.human else { return Ok(()) };
        let pos: BTreeMap<&str, [f32; 3]> = h.joints.iter().map(|j| (j.name.as_str(), a3(&j.position_m))).collect();
        self.rec.log(
            layout::human("joints"),
            &Points3D::new(h.joints.iter().map(|j| a3(&j.position_m))).with_radii([0.02]).with_colors(
                h.joints.iter().map(|j| {
                    let c = (j.confidence.clamp(0.0, 1.0) * 200.0) as u8 + 55;
                    rgb(c, c / 2, 40)
                }),
            ),
        )?;
        let bones: Vec<Vec<[f32; 3]>> =
            BONES.iter().filter_map(|(a, b)| Some(vec![*pos.get(a)?, *pos.get(b)?])).collect();
        self.rec.log(
            layout::human("bones"),
            &LineStrips3D::new(bones).with_colors([rgb(230, 150, 60)]).with_radii([0.01]),
        )?;
        Ok(())
    }

    fn contact_scene(&self) -> Result<(), ViewerError> {
        let none =
            Contacts { version: protocol::SCHEMA_VERSION, stamp_ns: 0, contacts: vec![], sensor_force_n: [0.0; 3] };
        let c = self.contacts.as_ref().unwrap_or(&none);
        let rec = &self.rec;
        rec.log(
            layout::contacts(),
            &Arrows3D::from_vectors(c.contacts.iter().map(|k| self.arrow(&Vector3::from(k.force_n))))
                .with_origins(c.contacts.iter().map(|k| a3(&k.point_m)))
                .with_colors([RED])
                .with_labels(c.contacts.iter().map(|k| format!("{:.1} N", Vector3::from(k.force_n).norm()))),
        )?;
        // The sensor reading at the sensor obstacle(s).
        let at: Vec<[f32; 3]> = self
            .obstacles
            .iter()
            .flat_map(|s| s.obstacles.iter())
            .filter(|o| self.sensor_obstacles.contains(&o.id))
            .map(|o| a3(&o.position_m))
            .collect();
        if let Some(p) = at.first() {
            let f = Vector3::from(c.sensor_force_n);
            rec.log(
                layout::sensor(),
                &Arrows3D::from_vectors([self.arrow(&f)])
                    .with_origins([*p])
                    .with_colors([rgb(255, 0, 255)])
                    .with_labels([format!("sensor {:.1} N", f.norm())]),
            )?;
        }
        Ok(())
    }
}

/// Bones drawn between named joints: the CMU motion-capture (BVH) skeleton and the Kinect v2
/// one. Joints of other skeletons are drawn as points only.
const BONES: &[(&str, &str)] = &[
    // CMU BVH
    ("Hips", "LowerBack"),
    ("LowerBack", "Spine"),
    ("Spine", "Spine1"),
    ("Spine1", "Neck"),
    ("Neck", "Neck1"),
    ("Neck1", "Head"),
    ("Spine1", "LeftShoulder"),
    ("LeftShoulder", "LeftArm"),
    ("LeftArm", "LeftForeArm"),
    ("LeftForeArm", "LeftHand"),
    ("Spine1", "RightShoulder"),
    ("RightShoulder", "RightArm"),
    ("RightArm", "RightForeArm"),
    ("RightForeArm", "RightHand"),
    ("Hips", "LHipJoint"),
    ("LHipJoint", "LeftUpLeg"),
    ("LeftUpLeg", "LeftLeg"),
    ("LeftLeg", "LeftFoot"),
    ("LeftFoot", "LeftToeBase"),
    ("Hips", "RHipJoint"),
    ("RHipJoint", "RightUpLeg"),
    ("RightUpLeg", "RightLeg"),
    ("RightLeg", "RightFoot"),
    ("RightFoot", "RightToeBase"),
    // Kinect v2
    ("SpineBase", "SpineMid"),
    ("SpineMid", "SpineShoulder"),
    ("SpineShoulder", "Neck"),
    ("Neck", "Head"),
    ("SpineShoulder", "ShoulderLeft"),
    ("ShoulderLeft", "ElbowLeft"),
    ("ElbowLeft", "WristLeft"),
    ("WristLeft", "HandLeft"),
    ("SpineShoulder", "ShoulderRight"),
    ("ShoulderRight", "ElbowRight"),
    ("ElbowRight", "WristRight"),
    ("WristRight", "HandRight"),
    ("SpineBase", "HipLeft"),
    ("HipLeft", "KneeLeft"),
    ("KneeLeft", "AnkleLeft"),
    ("AnkleLeft", "FootLeft"),
    ("SpineBase", "HipRight"),
    ("HipRight", "KneeRight"),
    ("KneeRight", "AnkleRight"),
    ("AnkleRight", "FootRight"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_count_messages_per_second_of_stamp_time() {
        let mut m = RateMeter::default();
        let mut got = None;
        for k in 0..=100u64 {
            got = m.tick(k * 10_000_000).or(got);
        }
        assert_eq!(got, Some(100.0), "101 messages 10 ms apart: 100 Hz");
        assert_eq!(m.tick(5), None, "time going back restarts the window");
    }

    #[test]
    fn activation_colours_go_from_green_to_red() {
        assert_eq!(activation_color(0.0), rgb(60, 200, 60));
        assert_eq!(activation_color(1.0), rgb(240, 40, 60));
        assert_eq!(activation_color(7.0), activation_color(1.0));
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = BridgeParams { scene_rate_hz: f64::NAN, ..BridgeParams::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("scene_rate_hz` = NaN"), "{e}");
        assert!(BridgeParams::default().validate().is_ok());
    }
}
