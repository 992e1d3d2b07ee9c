//! Key expressions, bound to their message types. No service types a key string.

use std::marker::PhantomData;

use crate::Message;
use crate::batch::Batch;
use crate::camera::{CameraDetections, CameraImage};
use crate::messages::{ArmCommand, ArmState, Contacts, ControllerStatus, ObstacleSet, Skeleton, TaskTargetMsg};

/// A concrete key expression carrying messages of type `M`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic<M> {
    key: String,
    _m: PhantomData<fn() -> M>,
}

impl<M: Message> Topic<M> {
    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// A per-cell topic: `veer/<cell>/<suffix>`.
#[derive(Debug, Clone, Copy)]
pub struct CellTopic<M> {
    suffix: &'static str,
    _m: PhantomData<fn() -> M>,
}

impl<M: Message> CellTopic<M> {
    const fn new(suffix: &'static str) -> Self {
        Self { suffix, _m: PhantomData }
    }

    /// The topic in `cell`.
    pub fn topic(&self, cell: &str) -> Topic<M> {
        Topic { key: format!("veer/{cell}/{}", self.suffix), _m: PhantomData }
    }

    /// The key suffix after `veer/<cell>/`.
    pub fn suffix(&self) -> &'static str {
        self.suffix
    }
}

/// A per-arm topic: `veer/<cell>/arm/<arm>/<suffix>`.
#[derive(Debug, Clone, Copy)]
pub struct ArmTopic<M> {
    suffix: &'static str,
    _m: PhantomData<fn() -> M>,
}

impl<M: Message> ArmTopic<M> {
    const fn new(suffix: &'static str) -> Self {
        Self { suffix, _m: PhantomData }
    }

    /// The topic of arm `arm` in `cell`.
    pub fn topic(&self, cell: &str, arm: &str) -> Topic<M> {
        Topic { key: format!("veer/{cell}/arm/{arm}/{}", self.suffix), _m: PhantomData }
    }

    /// The key suffix after `veer/<cell>/arm/<arm>/`.
    pub fn suffix(&self) -> &'static str {
        self.suffix
    }
}

/// Per-cell topics.
pub mod cell {
    use super::*;
    /// Obstacles seen by perception.
    pub const OBSTACLES: CellTopic<ObstacleSet> = CellTopic::new("perception/obstacles");
    /// A tracked person's skeleton (one message per person and observation).
    pub const SKELETON: CellTopic<Skeleton> = CellTopic::new("perception/skeleton");
    /// True contacts of the simulator.
    pub const CONTACTS: CellTopic<Contacts> = CellTopic::new("sim/contacts");
    /// The contacts of the last ~0.1 s, simulator → watchers (the viewer bridge).
    pub const CONTACTS_BATCH: CellTopic<Batch<Contacts>> = CellTopic::new("sim/batch/contacts");
    /// Frames of perception's camera (decimated, for viewers and recordings).
    pub const CAMERA_IMAGE: CellTopic<CameraImage> = CellTopic::new("perception/camera/image");
    /// What perception's camera pipeline found in its frames.
    pub const CAMERA_DETECTIONS: CellTopic<CameraDetections> = CellTopic::new("perception/camera/detections");

    /// Liveliness token key of a service: `veer/<cell>/health/<service>`.
    pub fn health(cell: &str, service: &str) -> String {
        format!("veer/{cell}/health/{service}")
    }

    /// Parameters of a service, read: `veer/<cell>/params/<service>` (a query without
    /// payload).
    pub fn params(cell: &str, service: &str) -> String {
        format!("veer/{cell}/params/{service}")
    }

    /// Parameters of a service, changed by `identity`:
    /// `veer/<cell>/params/<service>/set/<identity>` (a query with a JSON object). The
    /// secured cell lets only the `operator` identity query `…/set/operator`.
    pub fn params_set(cell: &str, service: &str, identity: &str) -> String {
        format!("veer/{cell}/params/{service}/set/{identity}")
    }
}

/// Per-arm topics.
pub mod arm {
    use super::*;
    /// Task reference for the arm.
    pub const TARGET: ArmTopic<TaskTargetMsg> = ArmTopic::new("target");
    /// Measured state, simulator → controller.
    pub const STATE: ArmTopic<ArmState> = ArmTopic::new("state");
    /// Command, controller → simulator.
    pub const COMMAND: ArmTopic<ArmCommand> = ArmTopic::new("command");
    /// Controller status.
    pub const STATUS: ArmTopic<ControllerStatus> = ArmTopic::new("status");
    /// The states of the last ~0.1 s, simulator → watchers (the viewer bridge): off the
    /// control path.
    pub const STATE_BATCH: ArmTopic<Batch<ArmState>> = ArmTopic::new("batch/state");
    /// The commands of the last ~0.1 s, controller → watchers.
    pub const COMMAND_BATCH: ArmTopic<Batch<ArmCommand>> = ArmTopic::new("batch/command");
    /// The controller statuses of the last ~0.1 s, controller → watchers.
    pub const STATUS_BATCH: ArmTopic<Batch<ControllerStatus>> = ArmTopic::new("batch/status");
    /// The task targets of the last ~0.1 s, perception → watchers.
    pub const TARGET_BATCH: ArmTopic<Batch<TaskTargetMsg>> = ArmTopic::new("batch/target");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_design() {
        assert_eq!(arm::STATE.topic("lab", "left").key(), "veer/lab/arm/left/state");
        assert_eq!(arm::COMMAND.topic("lab", "a0").key(), "veer/lab/arm/a0/command");
        assert_eq!(cell::OBSTACLES.topic("cell2").key(), "veer/cell2/perception/obstacles");
        assert_eq!(cell::health("lab", "sim"), "veer/lab/health/sim");
        assert_eq!(arm::STATE_BATCH.topic("lab", "left").key(), "veer/lab/arm/left/batch/state");
        assert_eq!(arm::STATUS_BATCH.topic("lab", "left").key(), "veer/lab/arm/left/batch/status");
    }
}
