//! Obstacles through a camera: the pipelines of [`vision`] fed by frames from a
//! [`FrameSource`] — rendered from the scenario's scripted obstacles and the arms
//! ([`Renderer`], a scenario's `[camera]`), a folder, a recording or a device — with the
//! robot's capsules at its latest state for the self-filter and the occlusion. Pure: frames
//! and states in, an [`ObstacleSet`] out. The camera's jobs by noun: the source brings
//! frames, the renderer draws them, the pipeline finds the obstacles, [`camera_view`] the
//! detections and the image; this cell keeps the schedule (which frame is due when: a frame
//! at each multiple of 1/rate of cell time), the counts and the newest obstacles.
//!
//! Between frames the last frame's obstacles are reported with that frame's stamp, so the
//! controller's stale-perception rule sees a camera that stops (a device gone, a file at
//! its end) and stops the task. A frame that cannot be used (corrupt, of the wrong size,
//! without a reading, out of order) is dropped and counted; the last obstacles stay, and
//! age.

use protocol::{CameraDetections, CameraImage, ObstacleMsg, ObstacleSet};
use scenario::camera::{CameraKind, CameraSpec};
use sim::distance::ArmGeometry;
use sim::{ArmData, ArmModel};
use vision::{Calibration, Camera, Capsule, DepthPipeline, TablePipeline};

use crate::camera_view;
use crate::frame_source::{FrameSource, Sight};
pub use crate::frames::Frame;
use crate::frames::{FolderFrames, FrameKind, RecordedFrames};
use crate::live::LiveFrames;
use crate::render::Renderer;

/// The pipeline behind a camera.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per camera, never moved in a loop
enum Pipeline {
    Table(TablePipeline),
    Depth(DepthPipeline),
}

#[derive(Debug, Clone)]
struct Arm {
    model: ArmModel,
    data: ArmData,
    geometry: ArmGeometry,
}

/// The robot a camera must not take for an obstacle: its arms at their latest states, as
/// capsules (the depth pipeline's self-filter, the occluders of a rendered scene).
#[derive(Debug, Clone)]
struct Robot {
    arms: Vec<Arm>,
    /// Whether each arm's state was given yet (no frame is taken before: the self-filter
    /// would not know where that arm is).
    seen: Vec<bool>,
    capsules: Vec<Capsule>,
}

impl Robot {
    /// The arms of `models`, at zero until their states come.
    fn of(models: &[ArmModel]) -> Self {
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
        let mut robot = Self { seen: vec![false; arms.len()], arms, capsules: Vec::new() };
        robot.update_capsules();
        robot
    }

    /// Arm `arm` at `q_rad` (states of other lengths, or not finite, are ignored: the
    /// controller refuses them).
    fn set_state(&mut self, arm: usize, q_rad: &[f64]) {
        if let Some(a) = self.arms.get_mut(arm)
            && q_rad.len() == a.model.dof()
            && q_rad.iter().all(|x| x.is_finite())
        {
            a.model.forward_kinematics(&mut a.data, q_rad);
            a.geometry.update(&a.data);
            self.seen[arm] = true;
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

    /// Whether every arm's state came.
    fn all_seen(&self) -> bool {
        !self.seen.contains(&false)
    }
}

/// A camera and its pipeline, with the robot it must not take for an obstacle.
#[derive(Debug)]
pub struct CameraCell {
    spec: CameraSpec,
    pipeline: Pipeline,
    /// The simulated camera (the frames of a scenario's `[camera]`, and [`Self::render`]).
    renderer: Renderer,
    /// Where the frames come from: the renderer, a folder, a recording, a device.
    source: Box<dyn FrameSource>,
    robot: Robot,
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
        let class_names = spec.table.classes.iter().map(|c| c.name.clone()).collect();
        let source = match spec.kind {
            CameraKind::Table => "camera-table",
            CameraKind::Depth => "camera-depth",
        };
        let renderer = Renderer::of(&spec);
        Ok(Self {
            source: Box::new(renderer.clone()),
            renderer,
            spec,
            pipeline,
            robot: Robot::of(models),
            class_names,
            next_frame: 0,
            frames: 0,
            dropped: 0,
            last_error: None,
            ended: None,
            last: ObstacleSet::new(0, source, Vec::new()),
            last_frame: None,
            view: camera_view::empty(source),
        })
    }

    /// Take the frames from `source` instead of rendering them (at its rate, if it sets one).
    pub fn play(&mut self, source: Box<dyn FrameSource>) {
        if let Some(fps) = source.fps() {
            self.spec.rate_hz = fps;
        }
        self.source = source;
    }

    /// Take the frames from a folder instead of rendering them (at the folder's rate).
    pub fn play_folder(&mut self, frames: FolderFrames) {
        self.play(Box::new(frames));
    }

    /// Take the frames of a recording instead of rendering them (at their recorded times).
    pub fn play_recording(&mut self, frames: RecordedFrames) {
        self.play(Box::new(frames));
    }

    /// Take the frames of a live device (the newest at each observation).
    pub fn play_live(&mut self, frames: LiveFrames) {
        self.play(Box::new(frames));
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
        self.robot.set_state(arm, q_rad);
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
        if !self.robot.all_seen() {
            return &self.last;
        }
        let kind = if self.spec.kind == CameraKind::Table { FrameKind::Color } else { FrameKind::Depth };
        let sight = Sight { t_s, due: self.due(t_s), index: self.next_frame, kind, truth, robot: &self.robot.capsules };
        let polled = self.source.poll(&sight);
        for why in polled.lost {
            self.drop_frame(t_s, why);
        }
        if let Some((frame, stamp_ns)) = polled.frame {
            self.on_frame(frame, stamp_ns);
        }
        if let Some(why) = polled.ended {
            self.end(why);
        }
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
        self.renderer.render(truth, &self.robot.capsules, self.next_frame)
    }

    /// A frame taken at `stamp_ns`: through the pipeline, then kept as the last frame (moved,
    /// not copied: 0.9 MB a colour frame); a frame that cannot be used is dropped and counted
    /// (the last obstacles stay).
    pub fn on_frame(&mut self, frame: Frame, stamp_ns: u64) {
        self.next_frame = (stamp_ns as f64 * 1e-9 * self.spec.rate_hz + 1e-9).floor() as u64 + 1;
        let v = &mut self.view;
        let result = match (&mut self.pipeline, &frame) {
            (Pipeline::Table(p), Frame::Color(img)) => match p.process(img, stamp_ns) {
                Ok(o) => {
                    let names = &self.class_names;
                    v.blobs = camera_view::of_table(o, |c| names.get(c).cloned().unwrap_or_default());
                    Ok(o.obstacles.clone())
                }
                Err(e) => Err(e.to_string()),
            },
            (Pipeline::Depth(p), Frame::Depth(d)) => match p.process(d, stamp_ns, &self.robot.capsules) {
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
                self.last_frame = Some(frame);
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

    /// The last frame used, as an image message, taken (asked once a frame): raw
    /// (`raw`: RGB8, its pixels moved in, not copied; 16-bit depth) or compressed (JPEG
    /// colour, 16-bit PNG depth).
    pub fn take_image(&mut self, raw: bool) -> Option<Result<CameraImage, String>> {
        let f = self.last_frame.take()?;
        Some(camera_view::image(f, self.last.stamp_ns, &self.view.camera, raw))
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
        &self.robot.capsules
    }
}
