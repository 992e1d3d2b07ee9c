//! Key expressions, bound to their message types, in one table: [`TOPICS`] says for every
//! topic its key, its type, which services write it and which read it, and whether
//! recordings keep it. The typed constants ([`cell`], [`arm`]), the recorder's and replay's
//! key → type map (`crate::any`), the secured cell's access rules (`veer certs`) and the
//! topic table of ARCHITECTURE.md are all read from it (its tests check the last two). No
//! service types a key string, and service names are [`Service`]s.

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

/// A service of a cell, by the name its liveliness token (`veer/<cell>/health/<name>`), its
/// parameters (`veer/<cell>/params/<name>`) and, in the secured cell, its identity carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Service {
    /// The simulator (`veer sim`), or the robot's interface in its place; `veer bench loop`
    /// plays it.
    Sim,
    /// The controller (`veer control`).
    Control,
    /// Perception (`veer perceive`).
    Perceive,
    /// The viewer bridge (`veer view`).
    View,
    /// The recorder (`veer record`).
    Record,
    /// The replay of a recording (`veer replay`), standing in for the services it recorded.
    Replay,
    /// The operator, who changes parameters (`veer param set`); not a service that runs.
    Operator,
}

impl Service {
    /// Every service and identity of a cell.
    pub const ALL: [Service; 7] =
        [Self::Sim, Self::Control, Self::Perceive, Self::View, Self::Record, Self::Replay, Self::Operator];

    /// Its name in keys and certificates.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Control => "control",
            Self::Perceive => "perceive",
            Self::View => "view",
            Self::Record => "record",
            Self::Replay => "replay",
            Self::Operator => "operator",
        }
    }
}

impl Service {
    /// Whether it declares a liveliness token (`health/<name>`): every service that runs.
    pub const fn has_token(self) -> bool {
        !matches!(self, Self::Operator)
    }

    /// Whether it serves its parameters (`params/<name>`, `params/<name>/set/<identity>`).
    pub const fn serves_params(self) -> bool {
        matches!(self, Self::Sim | Self::Control | Self::Perceive | Self::View)
    }

    /// The key patterns after `veer/<cell>/` it writes: its topics of [`TOPICS`], its
    /// parameters' queryables and its liveliness token — what the secured router lets it put.
    pub fn writes(self) -> Vec<String> {
        let mut keys: Vec<String> = TOPICS.iter().filter(|t| t.writers.contains(&self)).map(|t| t.pattern()).collect();
        if self.serves_params() {
            keys.push(format!("params/{self}/**"));
        }
        if self.has_token() {
            keys.push(format!("health/{self}"));
        }
        keys
    }
}

impl std::fmt::Display for Service {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a topic's key lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// `veer/<cell>/<suffix>`.
    Cell,
    /// `veer/<cell>/arm/<arm>/<suffix>`.
    Arm,
}

/// A row of the topic table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicInfo {
    /// Where its key lives.
    pub scope: Scope,
    /// The key after `veer/<cell>/` (or `veer/<cell>/arm/<arm>/`).
    pub suffix: &'static str,
    /// The message type's name (`Message::TYPE_NAME`; raw bytes for the benchmark's).
    pub type_name: &'static str,
    /// The services that publish it.
    pub writers: &'static [Service],
    /// The services that subscribe to it.
    pub readers: &'static [Service],
    /// Whether `veer record` keeps it (batches for watchers are not: the messages are).
    pub recorded: bool,
    /// Whether services of one host also exchange it over the bus's local path (Unix
    /// sockets beside Zenoh, for the lowest latency): the control loop's state and command.
    pub local: bool,
    /// Whether its messages are large (a camera frame: 24 kB JPEG, 0.9 MB raw), so that a
    /// publisher writes them into Zenoh's shared memory, which subscribers of one host map
    /// instead of receiving a copy through a socket.
    pub shm: bool,
}

impl TopicInfo {
    /// Its key pattern after `veer/<cell>/`: `arm/*/<suffix>` for an arm's.
    pub fn pattern(&self) -> String {
        match self.scope {
            Scope::Cell => self.suffix.to_string(),
            Scope::Arm => format!("arm/*/{}", self.suffix),
        }
    }

    /// Whether `rest`, a key after `veer/<cell>/`, is this topic's.
    pub fn matches(&self, rest: &str) -> bool {
        match self.scope {
            Scope::Cell => rest == self.suffix,
            Scope::Arm => rest
                .strip_prefix("arm/")
                .and_then(|r| r.split_once('/'))
                .is_some_and(|(arm, suffix)| !arm.is_empty() && suffix == self.suffix),
        }
    }
}

/// The topic of key `key` (`veer/<cell>/…`) in [`TOPICS`], if it is one of them.
pub fn of_key(key: &str) -> Option<&'static TopicInfo> {
    let rest = key.strip_prefix("veer/")?.split_once('/')?.1;
    TOPICS.iter().find(|t| t.matches(rest))
}

/// The table: typed constants in [`cell`] and [`arm`], and [`TOPICS`], from one list.
macro_rules! topics {
    (
        cell { $( $(#[doc = $cdoc:literal])+ $cname:ident: $cty:ty = $csuffix:literal,
                  [$($cw:ident),*] -> [$($cr:ident),*], recorded: $crec:literal $(, shm: $cshm:literal)?; )* }
        arm { $( $(#[doc = $adoc:literal])+ $aname:ident: $aty:ty = $asuffix:literal,
                 [$($aw:ident),*] -> [$($ar:ident),*], recorded: $arec:literal $(, local: $aloc:literal)?; )* }
        raw { $( $(#[doc = $rdoc:literal])+ $rname:ident = $rsuffix:literal,
                 [$($rw:ident),*] -> [$($rr:ident),*]; )* }
    ) => {
        /// Per-cell topics.
        pub mod cell {
            use super::*;
            $( $(#[doc = $cdoc])+ pub const $cname: CellTopic<$cty> = CellTopic::new($csuffix); )*
            $( $(#[doc = $rdoc])+ pub const $rname: &str = $rsuffix; )*

            /// Liveliness token key of a service: `veer/<cell>/health/<service>`.
            pub fn health(cell: &str, service: Service) -> String {
                format!("veer/{cell}/health/{service}")
            }

            /// Parameters of a service, read: `veer/<cell>/params/<service>` (a query without
            /// payload).
            pub fn params(cell: &str, service: Service) -> String {
                format!("veer/{cell}/params/{service}")
            }

            /// Parameters of a service, changed by `identity`:
            /// `veer/<cell>/params/<service>/set/<identity>` (a query with a JSON object). The
            /// secured cell lets only the `operator` identity query `…/set/operator`.
            pub fn params_set(cell: &str, service: Service, identity: &str) -> String {
                format!("veer/{cell}/params/{service}/set/{identity}")
            }
        }

        /// Per-arm topics.
        pub mod arm {
            use super::*;
            $( $(#[doc = $adoc])+ pub const $aname: ArmTopic<$aty> = ArmTopic::new($asuffix); )*
        }

        /// Every topic of a cell.
        pub const TOPICS: &[TopicInfo] = &[
            $( TopicInfo { scope: Scope::Cell, suffix: $csuffix, type_name: <$cty as Message>::TYPE_NAME,
                writers: &[$(Service::$cw),*], readers: &[$(Service::$cr),*], recorded: $crec, local: false,
                shm: false $(|| $cshm)? }, )*
            $( TopicInfo { scope: Scope::Arm, suffix: $asuffix, type_name: <$aty as Message>::TYPE_NAME,
                writers: &[$(Service::$aw),*], readers: &[$(Service::$ar),*], recorded: $arec,
                local: false $(|| $aloc)?, shm: false }, )*
            $( TopicInfo { scope: Scope::Cell, suffix: $rsuffix, type_name: "bytes",
                writers: &[$(Service::$rw),*], readers: &[$(Service::$rr),*], recorded: false, local: false,
                shm: false }, )*
        ];
    };
}

topics! {
    cell {
        /// Obstacles seen by perception (a replay of its recording stands in for it).
        OBSTACLES: ObstacleSet = "perception/obstacles", [Perceive, Replay] -> [Control, View, Record], recorded: true;
        /// A tracked person's skeleton (one message per person and observation).
        SKELETON: Skeleton = "perception/skeleton", [Perceive, Replay] -> [View, Record], recorded: true;
        /// True contacts of the simulator.
        CONTACTS: Contacts = "sim/contacts", [Sim] -> [View, Record], recorded: true;
        /// The contacts of the last ~0.1 s, simulator → watchers (the viewer bridge).
        CONTACTS_BATCH: Batch<Contacts> = "sim/batch/contacts", [Sim] -> [View], recorded: false;
        /// Frames of perception's camera (decimated, for viewers and recordings).
        CAMERA_IMAGE: CameraImage = "perception/camera/image", [Perceive, Replay] -> [View, Record], recorded: true,
            shm: true;
        /// What perception's camera pipeline found in its frames.
        CAMERA_DETECTIONS: CameraDetections = "perception/camera/detections", [Perceive, Replay] -> [View, Record],
            recorded: true;
    }
    arm {
        /// Task reference for the arm.
        TARGET: TaskTargetMsg = "target", [Perceive, Replay] -> [Control, View, Record], recorded: true, local: true;
        /// Measured state, simulator → controller.
        STATE: ArmState = "state", [Sim] -> [Control, Perceive, View, Record], recorded: true, local: true;
        /// Command, controller → simulator.
        COMMAND: ArmCommand = "command", [Control] -> [Sim, View, Record], recorded: true, local: true;
        /// Controller status.
        STATUS: ControllerStatus = "status", [Control] -> [Sim, View, Record], recorded: true;
        /// The states of the last ~0.1 s, simulator → watchers (the viewer bridge): off the
        /// control path.
        STATE_BATCH: Batch<ArmState> = "batch/state", [Sim] -> [View], recorded: false;
        /// The commands of the last ~0.1 s, controller → watchers.
        COMMAND_BATCH: Batch<ArmCommand> = "batch/command", [Control] -> [View], recorded: false;
        /// The controller statuses of the last ~0.1 s, controller → watchers.
        STATUS_BATCH: Batch<ControllerStatus> = "batch/status", [Control] -> [View], recorded: false;
        /// The task targets of the last ~0.1 s, perception → watchers.
        TARGET_BATCH: Batch<TaskTargetMsg> = "batch/target", [Perceive] -> [View], recorded: false;
    }
    raw {
        /// `veer bench loop`'s raw round trip: its pings (the bench plays the simulator).
        BENCH_PING = "bench/ping", [Sim] -> [Control];
        /// The echo of the pings (`veer bench echo`, beside the controller).
        BENCH_PONG = "bench/pong", [Control] -> [Sim];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_design() {
        assert_eq!(arm::STATE.topic("lab", "left").key(), "veer/lab/arm/left/state");
        assert_eq!(arm::COMMAND.topic("lab", "a0").key(), "veer/lab/arm/a0/command");
        assert_eq!(cell::OBSTACLES.topic("cell2").key(), "veer/cell2/perception/obstacles");
        assert_eq!(cell::health("lab", Service::Sim), "veer/lab/health/sim");
        assert_eq!(arm::STATE_BATCH.topic("lab", "left").key(), "veer/lab/arm/left/batch/state");
        assert_eq!(arm::STATUS_BATCH.topic("lab", "left").key(), "veer/lab/arm/left/batch/status");
        assert_eq!(of_key("veer/lab/arm/left/state").map(|t| t.type_name), Some(ArmState::TYPE_NAME));
        assert_eq!(of_key("veer/lab/arm//state"), None);
        assert_eq!(of_key("veer/lab/arm/left/state/x"), None);
        assert_eq!(of_key("veer/lab/perception/obstacles").map(|t| t.suffix), Some("perception/obstacles"));
        assert_eq!(of_key("other/lab/perception/obstacles"), None);
        let local: Vec<&str> = TOPICS.iter().filter(|t| t.local).map(|t| t.suffix).collect();
        assert_eq!(local, ["target", "state", "command"]);
        let shm: Vec<&str> = TOPICS.iter().filter(|t| t.shm).map(|t| t.suffix).collect();
        assert_eq!(shm, ["perception/camera/image"]);
    }

    #[test]
    fn the_table_has_one_row_per_key_and_every_topic_a_writer_and_a_reader() {
        for (i, t) in TOPICS.iter().enumerate() {
            assert!(!t.writers.is_empty() && !t.readers.is_empty(), "{t:?}");
            assert!(TOPICS[..i].iter().all(|u| u.pattern() != t.pattern()), "{} twice", t.pattern());
        }
        let names: Vec<&str> = Service::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(names, ["sim", "control", "perceive", "view", "record", "replay", "operator"]);
    }
}
