//! Obstacles through a camera: the pipelines of [`vision`] fed by frames — rendered from the
//! scenario's scripted obstacles and the arms (a scenario's `[camera]`), or recorded or live
//! frames — with the robot's capsules at its latest state for the self-filter and the
//! occlusion. Pure: frames and states in, an [`ObstacleSet`] out.
//!
//! Between frames the last frame's obstacles are reported with that frame's stamp, so the
//! controller's stale-perception rule sees a camera that stops (a device gone, a file at
//! its end) and stops the task. A frame that cannot be used (corrupt, of the wrong size,
//! without a reading, out of order) is dropped and counted; the last obstacles stay, and
//! age.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use protocol::{CameraDetections, CameraImage, ObstacleMsg, ObstacleSet, ShapeMsg};
use scenario::camera::{CameraKind, CameraSpec, RenderSpec};
use sim::distance::ArmGeometry;
use sim::{ArmData, ArmModel};
use vision::render::{DepthScene, Disc, Solid, TableScene, render_depth, render_table};
use vision::{Calibration, Camera, Capsule, DepthPipeline, TablePipeline};

use crate::camera_view;
pub use crate::frames::Frame;
use crate::frames::{Due, FolderFrames, FrameKind, RecordedFrames};
use crate::live::LiveFrames;
use crate::scenario_source::ns;

/// The pipeline behind a camera.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per camera, never moved in a loop
enum Pipeline {
    Table(TablePipeline),
    Depth(DepthPipeline),
}

/// Where the camera's frames come from.
#[derive(Debug)]
enum Feed {
    /// Rendered from the script and the arms.
    Sim,
    /// Files of a folder.
    Folder(FolderFrames),
    /// The frames of a recording.
    Recorded(RecordedFrames),
    /// A device.
    Live(LiveFrames),
}

#[derive(Debug, Clone)]
struct Arm {
    model: ArmModel,
    data: ArmData,
    geometry: ArmGeometry,
}

/// A camera and its pipeline, with the robot it must not take for an obstacle.
#[derive(Debug)]
pub struct CameraCell {
    spec: CameraSpec,
    pipeline: Pipeline,
    feed: Feed,
    arms: Vec<Arm>,
    /// Whether each arm's state was given yet (no frame is taken before: the self-filter
    /// would not know where that arm is).
    arms_seen: Vec<bool>,
    capsules: Vec<Capsule>,
    class_rgb: Vec<[u8; 3]>,
    class_names: Vec<String>,
    next_frame: u64,
    frames: u64,
    dropped: u64,
    last_error: Option<String>,
    ended: Option<String>,
    last: ObstacleSet,
    last_frame: Option<Frame>,
    view: CameraDetections,
}

/// The RGB of a class's hue range, fully saturated and fairly bright.
fn class_rgb(c: &vision::ColorClass) -> [u8; 3] {
    let [h0, h1] = c.hue_deg;
    let h = if h0 <= h1 { (h0 + h1) / 2.0 } else { ((h0 + h1 + 360.0) / 2.0) % 360.0 };
    let (s, v) = (0.85, 0.85);
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|u| ((u + m) * 255.0).round() as u8)
}

fn rotation(q: &[f64; 4]) -> Rotation3<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2])).to_rotation_matrix()
}

impl CameraCell {
    /// The camera of a scenario, watching the arms of `models`.
    pub fn of(spec: &CameraSpec, models: &[ArmModel]) -> Result<Self, String> {
        let pipeline = match spec.kind {
            CameraKind::Table => {
                // A simulated camera is calibrated exactly: four table points projected.
                let corners = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]];
                let cal = Calibration::of_camera(&spec.camera, spec.table_z_m, corners).map_err(|e| e.to_string())?;
                Pipeline::Table(TablePipeline::new(spec.table.clone(), cal)?)
            }
            CameraKind::Depth => Pipeline::Depth(DepthPipeline::new(spec.camera, spec.depth.clone())?),
        };
        Self::with(spec.clone(), pipeline, models)
    }

    /// A webcam on a calibrated table, for real frames.
    pub fn table(spec: CameraSpec, calibration: Calibration, models: &[ArmModel]) -> Result<Self, String> {
        let pipeline = Pipeline::Table(TablePipeline::new(spec.table.clone(), calibration)?);
        Self::with(spec, pipeline, models)
    }

    fn with(spec: CameraSpec, pipeline: Pipeline, models: &[ArmModel]) -> Result<Self, String> {
        let arms: Vec<Arm> = models
            .iter()
            .map(|m| {
                let mut data = ArmData::new(m);
                m.forward_kinematics(&mut data, &vec![0.0; m.dof()]);
                let mut geometry = ArmGeometry::new(m);
                geometry.update(&data);
                Arm { model: m.clone(), data, geometry }
            })
            .collect();
        let class_rgb = spec.table.classes.iter().map(class_rgb).collect();
        let class_names = spec.table.classes.iter().map(|c| c.name.clone()).collect();
        let source = match spec.kind {
            CameraKind::Table => "camera-table",
            CameraKind::Depth => "camera-depth",
        };
        let mut cell = Self {
            spec,
            pipeline,
            feed: Feed::Sim,
            arms_seen: vec![false; arms.len()],
            arms,
            capsules: Vec::new(),
            class_names,
            class_rgb,
            next_frame: 0,
            frames: 0,
            dropped: 0,
            last_error: None,
            ended: None,
            last: ObstacleSet::new(0, source, Vec::new()),
            last_frame: None,
            view: camera_view::empty(source),
        };
        cell.update_capsules();
        Ok(cell)
    }

    /// Take the frames from a folder instead of rendering them (at the folder's rate).
    pub fn play_folder(&mut self, frames: FolderFrames) {
        self.spec.rate_hz = frames.fps();
        self.feed = Feed::Folder(frames);
    }

    /// Take the frames of a recording instead of rendering them (at their recorded times).
    pub fn play_recording(&mut self, frames: RecordedFrames) {
        self.feed = Feed::Recorded(frames);
    }

    /// Take the frames of a live device (the newest at each observation).
    pub fn play_live(&mut self, frames: LiveFrames) {
        self.feed = Feed::Live(frames);
    }

    /// A table camera's calibration replaced (a real camera over the table).
    pub fn set_calibration(&mut self, calibration: Calibration) -> Result<(), String> {
        if self.spec.kind != CameraKind::Table {
            return Err("a calibration is for a table (colour) camera; this scenario's camera is a depth camera".into());
        }
        self.pipeline = Pipeline::Table(TablePipeline::new(self.spec.table.clone(), calibration)?);
        Ok(())
    }

    /// The latest joint positions of arm `arm` (states of other lengths are ignored: the
    /// controller refuses them).
    pub fn set_state(&mut self, arm: usize, q_rad: &[f64]) {
        if let Some(a) = self.arms.get_mut(arm)
            && q_rad.len() == a.model.dof()
            && q_rad.iter().all(|x| x.is_finite())
        {
            a.model.forward_kinematics(&mut a.data, q_rad);
            a.geometry.update(&a.data);
            self.arms_seen[arm] = true;
            self.update_capsules();
        }
    }

    fn update_capsules(&mut self) {
        self.capsules.clear();
        for a in &self.arms {
            for &(_, p, q, r) in a.geometry.capsules() {
                self.capsules.push(Capsule { a_m: p, b_m: q, radius_m: r });
            }
        }
    }

    /// Frames used, frames dropped, and why the last was dropped.
    pub fn counts(&self) -> (u64, u64, Option<&str>) {
        (self.frames, self.dropped, self.last_error.as_deref())
    }

    /// The obstacles of the last frame used.
    pub fn obstacles(&self) -> &ObstacleSet {
        &self.last
    }

    /// Whether a frame is due at `t_s` (frames at multiples of 1/rate_hz of cell time; the
    /// first state at or after each takes it).
    pub fn due(&self, t_s: f64) -> bool {
        (t_s * self.spec.rate_hz + 1e-9).floor() as u64 >= self.next_frame
    }

    /// The camera at `t_s`: when a frame is due, render `truth` (the scripted obstacles) and
    /// the arms — or take the recording's or the device's frame of that time — and run the
    /// pipeline on it. Returns the obstacles perceived. No frame is taken before every
    /// arm's state is known ([`Self::set_state`]).
    pub fn observe(&mut self, t_s: f64, truth: &[ObstacleMsg]) -> &ObstacleSet {
        if self.arms_seen.contains(&false) {
            return &self.last;
        }
        let kind = if self.spec.kind == CameraKind::Table { FrameKind::Color } else { FrameKind::Depth };
        // The feed is taken out while the frame goes through the pipeline (which needs the
        // cell), and put back.
        let mut feed = std::mem::replace(&mut self.feed, Feed::Sim);
        match &mut feed {
            Feed::Sim if self.due(t_s) => {
                let frame = self.render(truth);
                self.on_frame(&frame, ns(t_s));
            }
            Feed::Folder(f) if self.due(t_s) => match f.index_at(t_s) {
                Some(i) => match f.read(i, kind) {
                    Ok(frame) => self.on_frame(&frame, ns(t_s)),
                    Err(e) => self.drop_frame(t_s, e),
                },
                // After the last frame: nothing new, the obstacles age.
                None => self.end(format!("the last of the folder's {} frames was shown", f.len())),
            },
            Feed::Sim | Feed::Folder(_) => {}
            Feed::Recorded(r) => match r.take(t_s) {
                Due::Frame(at_s, img) => {
                    let what = format!("frame of {:.3} s", at_s);
                    match crate::frames::of_image(&what, img, kind) {
                        Ok(frame) => self.on_frame(&frame, ns(at_s)),
                        Err(e) => self.drop_frame(t_s, e),
                    }
                }
                Due::Nothing => {}
                Due::Ended => self.end(format!("the last of the recording's {} frames was shown", r.len())),
            },
            Feed::Live(l) => {
                let polled = l.poll();
                for why in polled.lost {
                    self.drop_frame(t_s, why);
                }
                if let Some(frame) = polled.frame {
                    self.on_frame(&frame, ns(t_s));
                }
                if let Some(why) = polled.ended {
                    self.end(why);
                }
            }
        }
        self.feed = feed;
        &self.last
    }

    /// No frame any more, and why.
    fn end(&mut self, why: String) {
        if self.next_frame != u64::MAX {
            self.next_frame = u64::MAX;
            self.ended = Some(why);
        }
    }

    /// Why the camera sends no frame any more (a folder or recording at its end, a device
    /// gone), once it does not.
    pub fn ended(&self) -> Option<&str> {
        self.ended.as_deref()
    }

    fn drop_frame(&mut self, t_s: f64, reason: String) {
        self.next_frame = (t_s * self.spec.rate_hz + 1e-9).floor() as u64 + 1;
        self.dropped += 1;
        self.last_error = Some(reason);
    }

    /// The frame the simulated camera takes of `truth` now.
    pub fn render(&self, truth: &[ObstacleMsg]) -> Frame {
        let r: &RenderSpec = &self.spec.render;
        let seed = r.seed.wrapping_add(self.next_frame);
        match self.spec.kind {
            CameraKind::Table => {
                let mut scene = TableScene::new(self.spec.table_z_m);
                scene.effects = vision::Effects {
                    noise_sigma: r.noise_sigma,
                    blur_sigma_px: r.blur_sigma_px,
                    lighting_falloff: r.lighting_falloff,
                    seed,
                };
                for (i, o) in truth.iter().enumerate() {
                    let radius_m = match &o.shape {
                        ShapeMsg::Sphere { radius_m } | ShapeMsg::Capsule { radius_m, .. } => *radius_m,
                        ShapeMsg::Box { half_extents_m } => half_extents_m[0].max(half_extents_m[1]),
                        ShapeMsg::Hull { points_m } => points_m.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max),
                    };
                    let rgb = self.class_rgb.get(i % self.class_rgb.len().max(1)).copied().unwrap_or([200, 30, 30]);
                    scene.discs.push(Disc { center_m: [o.position_m[0], o.position_m[1]], radius_m, rgb });
                }
                scene.occluders = self.capsules.clone();
                Frame::Color(render_table(&self.spec.camera, &scene))
            }
            CameraKind::Depth => {
                let solids = truth.iter().map(solid).collect();
                let scene = DepthScene {
                    solids,
                    robot: self.capsules.clone(),
                    floor_z_m: r.floor_z_m,
                    noise_mm_at_1m: r.noise_mm_at_1m,
                    seed,
                };
                Frame::Depth(render_depth(&self.spec.camera, &scene).0)
            }
        }
    }

    /// A frame taken at `stamp_ns`: through the pipeline; a frame that cannot be used is
    /// dropped and counted (the last obstacles stay).
    pub fn on_frame(&mut self, frame: &Frame, stamp_ns: u64) {
        self.next_frame = (stamp_ns as f64 * 1e-9 * self.spec.rate_hz + 1e-9).floor() as u64 + 1;
        let v = &mut self.view;
        let result = match (&mut self.pipeline, frame) {
            (Pipeline::Table(p), Frame::Color(img)) => match p.process(img, stamp_ns) {
                Ok(o) => {
                    let names = &self.class_names;
                    v.blobs = camera_view::of_table(o, |c| names.get(c).cloned().unwrap_or_default());
                    Ok(o.obstacles.clone())
                }
                Err(e) => Err(e.to_string()),
            },
            (Pipeline::Depth(p), Frame::Depth(d)) => match p.process(d, stamp_ns, &self.capsules) {
                Ok(o) => {
                    (v.cloud_m, v.labels) = camera_view::of_depth(o);
                    Ok(o.obstacles.clone())
                }
                Err(e) => Err(e.to_string()),
            },
            (Pipeline::Table(_), Frame::Depth(_)) => Err("a depth frame for the table (colour) camera".into()),
            (Pipeline::Depth(_), Frame::Color(_)) => Err("a colour frame for the depth camera".into()),
        };
        match result {
            Ok(list) => {
                self.frames += 1;
                self.last.stamp_ns = stamp_ns;
                self.last.obstacles = list;
                self.last_frame = Some(frame.clone());
                self.view.stamp_ns = stamp_ns;
            }
            Err(e) => {
                self.dropped += 1;
                self.last_error = Some(e);
            }
        }
        self.view.frames = self.frames;
        self.view.dropped = self.dropped;
        self.view.last_drop = self.last_error.clone().unwrap_or_default();
    }

    /// What the pipeline found in the last frame used, with the counts.
    pub fn detections(&self) -> &CameraDetections {
        &self.view
    }

    /// The last frame used, as an image message (JPEG colour, 16-bit PNG depth).
    pub fn image(&self) -> Option<Result<CameraImage, String>> {
        let f = self.last_frame.as_ref()?;
        Some(camera_view::image(f, self.last.stamp_ns, &self.view.camera))
    }

    /// Whether frames still come (a folder that ended or a device gone does not).
    pub fn live(&self) -> bool {
        self.next_frame != u64::MAX
    }

    /// Table (colour) or depth camera.
    pub fn kind(&self) -> CameraKind {
        self.spec.kind
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.spec.camera
    }

    /// The robot's capsules now.
    pub fn capsules(&self) -> &[Capsule] {
        &self.capsules
    }
}

/// The solid a depth camera sees of an obstacle (a hull as its bounding box).
fn solid(o: &ObstacleMsg) -> Solid {
    let c = Vector3::from(o.position_m);
    let r = rotation(&o.orientation_xyzw);
    match &o.shape {
        ShapeMsg::Sphere { radius_m } => Solid::Sphere { center_m: c, radius_m: *radius_m },
        ShapeMsg::Capsule { half_length_m, radius_m } => {
            let axis = r * Vector3::z() * *half_length_m;
            Solid::Capsule(Capsule { a_m: c - axis, b_m: c + axis, radius_m: *radius_m })
        }
        ShapeMsg::Box { half_extents_m } => {
            Solid::Box { center_m: c, half_extents_m: (*half_extents_m).into(), rotation: r }
        }
        ShapeMsg::Hull { points_m } => {
            let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
            for p in points_m {
                lo = lo.inf(&Vector3::from(*p));
                hi = hi.sup(&Vector3::from(*p));
            }
            Solid::Box { center_m: c + r * ((lo + hi) / 2.0), half_extents_m: (hi - lo) / 2.0, rotation: r }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_colours_fall_in_their_classes() {
        for c in vision::ColorClass::defaults() {
            let (h, s, v) = vision::color::hsv(class_rgb(&c));
            assert!(c.contains(h, s, v), "{} → {:?}", c.name, class_rgb(&c));
        }
    }
}
