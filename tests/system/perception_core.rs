//! Perception's one schedule (`perception::PerceptionCore`): the in-process cell and the
//! lockstep perception service call the same core, so what the services publish — recorded
//! by `veer record` — is what the in-process run shows its observer, message for message:
//! for a camera scenario (`fig15-camera`: rendered frames through the colour pipeline, the
//! detections of every frame) and a person scenario (`dual-lwr-imitation`: the capture's
//! skeleton, the imitating arms' targets, the limbs as obstacles).

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use protocol::{CameraDetections, Message, ObstacleSet, Skeleton, TaskTargetMsg, arm, cell};

use crate::common::{self, connect, free_port, interrupt, runtime, shared, spawn, veer, wait_alive};

/// Seconds of each scenario run, both ways.
const DURATION_S: f64 = 2.0;

/// Perception's messages of a run, in order.
#[derive(Debug, Default, PartialEq)]
struct Messages {
    skeletons: Vec<Skeleton>,
    obstacles: Vec<ObstacleSet>,
    detections: Vec<CameraDetections>,
    /// Per arm.
    targets: Vec<Vec<TaskTargetMsg>>,
}

/// `msg` after `list`, unless it equals the last one: the services answer a state the
/// simulator sent again while it waited once more, with the same messages.
fn push_new<M: PartialEq + Clone>(list: &mut Vec<M>, msg: &M) {
    if list.last() != Some(msg) {
        list.push(msg.clone());
    }
}

impl scenario::Observer for Messages {
    fn skeleton(&mut self, msg: &Skeleton) {
        push_new(&mut self.skeletons, msg);
    }
    fn obstacles(&mut self, msg: &ObstacleSet) {
        push_new(&mut self.obstacles, msg);
    }
    fn target(&mut self, arm: usize, msg: &TaskTargetMsg) {
        if self.targets.len() <= arm {
            self.targets.resize_with(arm + 1, Vec::new);
        }
        push_new(&mut self.targets[arm], msg);
    }
    fn camera(&mut self, detections: &CameraDetections, _image: Option<&protocol::CameraImage>) {
        push_new(&mut self.detections, detections);
    }
}

/// The in-process run of `name` for [`DURATION_S`].
fn in_process(name: &str) -> Messages {
    let mut s = scenario::catalog::load(name).unwrap();
    s.duration_s = DURATION_S;
    let mut seen = Messages::default();
    ::cell::inprocess::run_observed(&s, |_| {}, &mut seen).unwrap();
    seen
}

/// The messages of type `M` on `key`, in the order recorded (as [`push_new`] takes them).
fn on_key<M: Message + PartialEq + Clone>(rec: &recording::Recording, key: &str) -> Vec<M> {
    let mut out: Vec<M> = Vec::new();
    for m in rec.messages.iter().filter(|m| m.key == key) {
        push_new(&mut out, &protocol::decode::<M>(&m.bytes).unwrap());
    }
    out
}

/// The lockstep services' run of `name` for [`DURATION_S`], perception's messages recorded.
fn over_the_bus(name: &str, dir: &Path) -> Messages {
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let c = format!("p{port}");
    let file = dir.join("perception.mcap");
    let _router = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    let mut rec = spawn(
        &["record", "perception/**", "arm/*/target", "-o", file.to_str().unwrap(), "--connect", &ep, "--cell", &c],
        &dir.join("record.log"),
    );
    let services = ["control", "perceive"].map(|s| {
        spawn(&[s, "--scenario", name, "--lockstep", "--connect", &ep, "--cell", &c], &dir.join(format!("{s}.log")))
    });
    runtime().block_on(async {
        let bus = connect(port, &c).await;
        for s in ["record", "control", "perceive"] {
            wait_alive(&bus, s).await;
        }
    });
    let st = veer()
        .args(["sim", "--scenario", name, "--lockstep", "--duration-s", &DURATION_S.to_string(), "--connect", &ep])
        .args(["--cell", &c, "--out"])
        .arg(dir.join("sim"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "the lockstep simulator failed");
    std::thread::sleep(Duration::from_millis(500));
    assert!(interrupt(&mut rec, Duration::from_secs(10)).success(), "the recorder closes its file on Ctrl-C");
    drop(services);
    let rec = recording::read(&file, recording::Strictness::Strict).unwrap();
    let setup = scenario::build(&scenario::catalog::load(name).unwrap()).unwrap();
    Messages {
        skeletons: on_key(&rec, cell::SKELETON.topic(&c).key()),
        obstacles: on_key(&rec, cell::OBSTACLES.topic(&c).key()),
        detections: on_key(&rec, cell::CAMERA_DETECTIONS.topic(&c).key()),
        targets: setup.arm_names().iter().map(|n| on_key(&rec, arm::TARGET.topic(&c, n).key())).collect(),
    }
}

/// `bus`'s messages are `local`'s, with at most the answer to one state more (the state the
/// simulator publishes at its end).
fn same<M: PartialEq + std::fmt::Debug>(what: &str, local: &[M], bus: &[M]) {
    assert!(!local.is_empty(), "{what}: the in-process run sent none");
    assert!(
        bus.len() >= local.len() && bus.len() <= local.len() + 1,
        "{what}: {} over the bus, {} in process",
        bus.len(),
        local.len()
    );
    for (i, (l, b)) in local.iter().zip(bus).enumerate() {
        assert_eq!(l, b, "{what} #{i} differs between the in-process run and the services");
    }
}

fn check(name: &str, camera: bool, person: bool) {
    let dir = common::tmp("perception-core", name);
    let local = in_process(name);
    let bus = over_the_bus(name, &dir);
    same("obstacle sets", &local.obstacles, &bus.obstacles);
    assert_eq!(local.targets.len(), bus.targets.len(), "arms with targets");
    for (a, (l, b)) in local.targets.iter().zip(&bus.targets).enumerate() {
        same(&format!("arm {a}'s targets"), l, b);
    }
    if camera {
        same("camera detections", &local.detections, &bus.detections);
        assert!(local.detections.iter().any(|d| !d.blobs.is_empty()), "the camera found nothing in {name}");
    } else {
        assert!(local.detections.is_empty() && bus.detections.is_empty(), "{name} has no camera");
    }
    if person {
        same("skeletons", &local.skeletons, &bus.skeletons);
    } else {
        assert!(local.skeletons.is_empty() && bus.skeletons.is_empty(), "{name} has no person");
    }
}

#[test]
fn a_camera_scenario_sends_the_same_messages_in_process_and_over_the_bus() {
    let _machine = shared();
    check("fig15-camera", true, false);
}

#[test]
fn a_person_scenario_sends_the_same_messages_in_process_and_over_the_bus() {
    let _machine = shared();
    check("dual-lwr-imitation", false, true);
}
