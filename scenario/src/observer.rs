//! What an in-process run shows an observer (the viewer bridge): the messages the services
//! would exchange on the bus, in the order they would: the person's skeleton (when the
//! scenario has one), obstacles (and what the camera saw, when it has one), every arm's
//! target and state, then per arm the controller's status and command, then the contacts.

/// Sees every message of an in-process run.
pub trait Observer {
    /// A person's skeleton, as perception saw it.
    fn skeleton(&mut self, _msg: &protocol::Skeleton) {}
    /// Perception's obstacles.
    fn obstacles(&mut self, _msg: &protocol::ObstacleSet) {}
    /// An arm's task target.
    fn target(&mut self, _arm: usize, _msg: &protocol::TaskTargetMsg) {}
    /// An arm's state.
    fn state(&mut self, _arm: usize, _msg: &protocol::ArmState) {}
    /// A controller's status (with its compute time).
    fn status(&mut self, _arm: usize, _msg: &protocol::ControllerStatus) {}
    /// A controller's command.
    fn command(&mut self, _arm: usize, _msg: &protocol::ArmCommand) {}
    /// The simulator's contacts and force-sensor reading.
    fn contacts(&mut self, _msg: &protocol::Contacts) {}
    /// What the obstacle camera found in a new frame, with the frame when one is due
    /// (every [`Observer::camera_image_gap_ns`] of cell time).
    fn camera(&mut self, _detections: &protocol::CameraDetections, _image: Option<&protocol::CameraImage>) {}
    /// How often this observer wants the camera's frames (ns); `None`: never (the frames
    /// are then not even encoded).
    fn camera_image_gap_ns(&self) -> Option<u64> {
        None
    }
}

/// Observes nothing.
impl Observer for () {}
