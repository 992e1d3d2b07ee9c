//! Entity paths and the blueprint: where every element lives in the Rerun store, and how the
//! viewer lays it out (one tab per arm: the 3D scene and the event log beside a grid of
//! plots).

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Grid, Horizontal, SelectionPanel, Spatial2DView, Spatial3DView, Tabs,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// Root of the 3D scene.
pub const WORLD: &str = "world";
/// The event log.
pub const EVENTS: &str = "events";
/// Total true contact force (N).
pub const CONTACT_FORCE: &str = "plots/forces/contact_n";
/// Force-sensor reading magnitude (N).
pub const SENSOR_FORCE: &str = "plots/forces/sensor_n";

/// Entity paths of one arm.
#[derive(Debug, Clone)]
pub struct ArmPaths {
    /// Link capsules.
    pub links: String,
    /// Joint frames (axis triads).
    pub joints: String,
    /// End effector.
    pub ee: String,
    /// End-effector trail.
    pub ee_trail: String,
    /// Current task target.
    pub target: String,
    /// Task target path so far.
    pub target_path: String,
    /// Critical points: distance vectors from the robot to the other body.
    pub critical: String,
    /// Virtual forces at the critical points.
    pub virtual_forces: String,
    /// Tactile bumpers.
    pub bumpers: String,
    /// Plots of this arm.
    pub plots: String,
    /// Per-link minimum distance (children `link_<k>`, `d_m`, `d_b`).
    pub distance: String,
    /// Task tracking error.
    pub tracking_error: String,
    /// Activations (children named after the gain: `alpha_v`, `alpha_h`, `lambda`, `alpha_f`,
    /// `alpha_t`).
    pub activation: String,
    /// Joint positions as fractions of their range (children `fraction`, `limits`).
    pub q: String,
    /// Joint velocities as fractions of their limit (children `fraction`, `limits`).
    pub qd: String,
    /// Applied joint torques (N·m).
    pub tau: String,
    /// Commanded values (rad/s in velocity mode, N·m in torque mode).
    pub command: String,
    /// Controller compute time of each step (µs).
    pub compute_time: String,
    /// `q/fraction`, `q/limits`, `qd/fraction`, `qd/limits`, `distance/d_m`,
    /// `distance/d_b`, spelled out once.
    pub q_fraction: String,
    /// See [`ArmPaths::q_fraction`].
    pub q_limits: String,
    /// Joint-space task targets as fractions of the joint ranges, beside `q/fraction`:
    /// desired against actual joint angles (imitation, joint oscillation).
    pub q_target: String,
    /// See [`ArmPaths::q_fraction`].
    pub qd_fraction: String,
    /// See [`ArmPaths::q_fraction`].
    pub qd_limits: String,
    /// See [`ArmPaths::q_fraction`].
    pub d_m: String,
    /// See [`ArmPaths::q_fraction`].
    pub d_b: String,
    /// Topic labels of the message rates: `arm/<name>/state`, `…/status`, `…/command`,
    /// `…/target`.
    pub topics: [String; 4],
}

impl ArmPaths {
    /// Paths of arm `name`.
    pub fn new(name: &str) -> Self {
        let w = format!("{WORLD}/{name}");
        let p = format!("plots/{name}");
        Self {
            links: format!("{w}/links"),
            joints: format!("{w}/joints"),
            ee: format!("{w}/ee"),
            ee_trail: format!("{w}/ee_trail"),
            target: format!("{w}/target"),
            target_path: format!("{w}/target_path"),
            critical: format!("{w}/critical"),
            virtual_forces: format!("{w}/virtual_forces"),
            bumpers: format!("{w}/bumpers"),
            distance: format!("{p}/distance"),
            tracking_error: format!("{p}/tracking_error"),
            activation: format!("{p}/activation"),
            q: format!("{p}/q"),
            qd: format!("{p}/qd"),
            tau: format!("{p}/tau_nm"),
            command: format!("{p}/command"),
            compute_time: format!("{p}/compute_time_us"),
            q_fraction: format!("{p}/q/fraction"),
            q_limits: format!("{p}/q/limits"),
            q_target: format!("{p}/q/target"),
            qd_fraction: format!("{p}/qd/fraction"),
            qd_limits: format!("{p}/qd/limits"),
            d_m: format!("{p}/distance/d_m"),
            d_b: format!("{p}/distance/d_b"),
            topics: ["state", "status", "command", "target"].map(|t| format!("arm/{name}/{t}")),
            plots: p,
        }
    }
}

/// Obstacles of one shape kind.
pub fn obstacles(kind: &str) -> String {
    format!("{WORLD}/obstacles/{kind}")
}

/// The obstacle camera's frames (a 2-D space of their own).
pub const CAMERA_IMAGE: &str = "camera/image";
/// The blobs found in them.
pub const CAMERA_BLOBS: &str = "camera/image/blobs";

/// The depth camera's voxel cloud, in the 3-D scene.
pub fn camera_cloud() -> String {
    format!("{WORLD}/camera/cloud")
}

/// Human skeleton parts (`joints`, `bones`).
pub fn human(part: &str) -> String {
    format!("{WORLD}/human/{part}")
}

/// True contacts (arrows at the contact points).
pub fn contacts() -> String {
    format!("{WORLD}/contacts")
}

/// The force-sensor reading at the sensor obstacle (the rod).
pub fn sensor() -> String {
    format!("{WORLD}/sensor")
}

/// Message rate of a topic (Hz of simulated time).
pub fn rate(topic: &str) -> String {
    format!("plots/bus/rate_hz/{}", sanitize(topic))
}

/// Dropped (bad) messages of a topic, cumulative.
pub fn dropped(topic: &str) -> String {
    format!("plots/bus/dropped/{}", sanitize(topic))
}

/// A key expression as one entity-path part.
fn sanitize(topic: &str) -> String {
    topic.trim_start_matches("veer/").replace('/', "_")
}

/// The viewer layout: one tab per arm, each with the 3D scene and the event log on the
/// left and a grid of that arm's plots on the right.
pub fn blueprint(arm_names: &[String], camera: bool) -> Blueprint {
    let mut tabs: Vec<ContainerLike> = arm_names.iter().map(|n| arm_tab(n).into()).collect();
    if camera {
        tabs.push(Spatial2DView::new("camera").with_origin("camera").into());
    }
    Blueprint::new(Tabs::new(tabs))
        .with_auto_views(false)
        .with_auto_layout(false)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_timeline(crate::TIMELINE))
}

fn arm_tab(name: &str) -> Horizontal {
    let p = ArmPaths::new(name);
    let series = |title: &str, contents: &[String]| -> ContainerLike {
        TimeSeriesView::new(title).with_contents(contents.iter().map(|c| format!("{c}/**"))).into()
    };
    let plots = Grid::new([
        series("distance (m): links, d_m, d_b", std::slice::from_ref(&p.distance)),
        series("tracking error and activations", &[p.tracking_error.clone(), p.activation.clone()]),
        series("joint positions and targets (fraction of range)", std::slice::from_ref(&p.q)),
        series("joint velocities (fraction of limit)", std::slice::from_ref(&p.qd)),
        series("torques (N·m), commands, forces (N)", &[p.tau.clone(), p.command.clone(), "plots/forces".to_string()]),
        series("compute time (µs), bus rates (Hz), drops", &[p.compute_time.clone(), "plots/bus".to_string()]),
    ])
    .with_grid_columns(2)
    .with_name("plots");
    let left = Vertical::new([
        Spatial3DView::new("3D").with_origin(WORLD).into(),
        TextLogView::new("events").with_contents([EVENTS.to_string()]).into(),
    ])
    .with_row_shares([3.0, 1.0]);
    Horizontal::new([left.into(), plots.into()]).with_name(name).with_column_shares([2.0, 3.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_per_arm_and_topics_become_one_part() {
        let p = ArmPaths::new("left");
        assert_eq!(p.links, "world/left/links");
        assert_eq!(p.distance, "plots/left/distance");
        assert_eq!(rate("veer/lab/arm/left/state"), "plots/bus/rate_hz/lab_arm_left_state");
        assert_eq!(dropped("veer/lab/perception/obstacles"), "plots/bus/dropped/lab_perception_obstacles");
    }
}
