//! Perception on the bus (`veer perceive`): answers the simulator's clock (the states of the
//! first arm) with obstacles, at most at `obstacle_rate_hz` in real time and every state in
//! lockstep, with every arm's task target at every state, and with the person's skeleton
//! (at the obstacle rate) when there is one.
//!
//! Where the person comes from (`--source`): `scenario` (its `[human]` capture), `bvh FILE`
//! (another capture, with `--speed`, `--start-s`, `--no-loop`), `skeleton-json` (lines of
//! an external tracker on `--udp ADDR` or `--stdin`, see `human::json`) or `camera` (the
//! MediaPipe sidecar on `--camera SRC`). Imitating arms follow whichever it is.

use std::sync::{Arc, Mutex};

use anyhow::anyhow;
use bus::{Bus, BusError, Drops, Pub, ServiceArgs, Stop, Throttled, latest, wait_stop};
use protocol::{ArmState, Topic, arm, cell};

use crate::core::{Outputs, PerceptionCore};
use crate::feed::{self, PersonFeed};
use crate::out::{PerceiveOut, lock};
use crate::{PerceiveConfig, PerceiveParams, Scene};

/// The perception service: scenario `common.scenario` as `config` says.
pub async fn run(common: ServiceArgs, config: PerceiveConfig, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let s = scenario::catalog::load(&common.scenario)?;
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let mut scene = Scene::of(&s, &setup).map_err(|e| anyhow!(e))?;
    let ros_camera = crate::setup::camera(&config, &s, &mut scene)?;
    let feed = crate::setup::person(&config, &s, &mut scene)?;
    let c = bus.cell().to_string();
    let _ros_camera = match ros_camera {
        Some(cam) => Some(crate::ros_camera::subscribe(&bus, cam).await?),
        None => None,
    };
    if !(config.image_rate_hz.is_finite() && config.image_rate_hz >= 0.0) {
        return Err(anyhow!("--image-rate-hz {} must be a rate in Hz (0: never)", config.image_rate_hz));
    }
    let initial = PerceiveParams { obstacle_rate_hz: config.obstacle_rate_hz };
    initial.validate().map_err(|e| anyhow!("--obstacle-rate-hz: {e}"))?;
    let params = Arc::new(Mutex::new(initial));
    let _params_task =
        bus::serve_params(&bus, protocol::Service::Perceive, params.clone(), PerceiveParams::validate).await?;
    // Lockstep: nothing may be lost on the way to any subscriber (a recorder replays it).
    let lockstep = common.lockstep;
    let obstacles_pub = publisher(&bus, &cell::OBSTACLES.topic(&c), lockstep).await?;
    let skeleton_pub = publisher(&bus, &cell::SKELETON.topic(&c), lockstep).await?;
    let image_pub = publisher(&bus, &cell::CAMERA_IMAGE.topic(&c), lockstep).await?;
    let detections_pub = publisher(&bus, &cell::CAMERA_DETECTIONS.topic(&c), lockstep).await?;
    let (mut target_pubs, mut target_batches) = (Vec::new(), Vec::new());
    for n in &names {
        target_pubs.push(publisher(&bus, &arm::TARGET.topic(&c, n), lockstep).await?);
        target_batches.push(bus::Batcher::new(&bus, &arm::TARGET_BATCH.topic(&c, n), bus::WATCH_PERIOD).await?);
    }
    let image_gap_ns = (config.image_rate_hz > 0.0).then(|| (1e9 / config.image_rate_hz) as u64);
    let out = Arc::new(Mutex::new(PerceiveOut {
        core: PerceptionCore::new(scene, image_gap_ns)
            .with_raw_images(config.image_encoding == crate::params::ImageCoding::Raw),
        outputs: Outputs::default(),
        obstacles_pub,
        skeleton_pub,
        target_pubs,
        target_batches,
        now_s: 0.0,
        failed: Throttled::new(),
        image_pub,
        detections_pub,
        frame_drops: Throttled::new(),
    }));
    let _feed_task = match feed {
        PersonFeed::Lines(lines, placement) => Some(feed::spawn(lines, placement, out.clone(), stop.clone())),
        PersonFeed::None => None,
    };
    // The clock is the simulator's: perception answers the states of the first arm. The
    // token says "alive" once subscribed: whoever waits for it may publish the first state.
    let clock = arm::STATE.topic(&c, &names[0]);
    let kind = config.person.name();
    // A camera sees the arms too (its self-filter, the simulated camera's occlusion): it
    // follows every arm's state, in lockstep the state of the same step as the clock's.
    let watch_arms = lock(&out).core.scene().camera().is_some();
    if lockstep {
        let mut states = bus.queue_subscriber(&clock, 256).await?;
        let mut others = Vec::new();
        if watch_arms {
            for n in &names[1..] {
                others.push(bus.queue_subscriber::<ArmState>(&arm::STATE.topic(&c, n), 256).await?);
            }
        }
        let mut newest: Vec<Option<u64>> = vec![None; others.len()];
        let _token = bus.liveliness(protocol::Service::Perceive).await?;
        tracing::info!(scenario = %s.name, source = %kind, lockstep, "perception running");
        'steps: loop {
            let state = tokio::select! {
                s = states.next() => match s { Some(s) => s, None => break },
                _ = wait_stop(stop.clone()) => break,
            };
            // The other arms' states of this step: the newest taken so far may already be
            // it (the simulator publishes a waiting state again, so states come twice).
            for (i, q) in others.iter_mut().enumerate() {
                while newest[i].is_none_or(|s| s < state.seq) {
                    let other = tokio::select! {
                        s = q.next() => match s { Some(s) => s, None => break 'steps },
                        _ = wait_stop(stop.clone()) => break 'steps,
                    };
                    newest[i] = Some(other.seq);
                    lock(&out).core.set_state(i + 1, &other.q_rad);
                }
            }
            lock(&out).answer(&state, 0);
        }
    } else {
        let mut watchers = Vec::new();
        if watch_arms {
            for (i, n) in names.iter().enumerate().skip(1) {
                let o = out.clone();
                watchers.push(
                    bus.on_message(&arm::STATE.topic(&c, n), move |st: ArmState, _: &Drops| {
                        lock(&o).core.set_state(i, &st.q_rad);
                    })
                    .await?,
                );
            }
        }
        let answering = out.clone();
        let handler = bus
            .on_message(&clock, move |state: ArmState, _: &Drops| {
                let gap_ns = (1e9 / latest(&params).obstacle_rate_hz) as u64;
                lock(&answering).answer(&state, gap_ns);
            })
            .await?;
        let _token = bus.liveliness(protocol::Service::Perceive).await?;
        tracing::info!(scenario = %s.name, source = %kind, lockstep, "perception running");
        wait_stop(stop).await;
        drop(handler);
        drop(watchers);
    }
    let mut o = lock(&out);
    let scene = o.core.scene();
    let dropped = scene.human().map_or(0, |h| h.dropped());
    let (frames, frames_dropped) = scene.camera().map_or((0, 0), |c| (c.counts().0, c.counts().1));
    tracing::info!(skeletons_not_followed = dropped, frames, frames_dropped, "perception stopped");
    Ok(())
}

/// A publisher of `topic`: reliable in lockstep (it waits rather than drop), else dropping
/// on congestion (the newest matters).
async fn publisher<M: protocol::Message>(bus: &Bus, topic: &Topic<M>, reliable: bool) -> Result<Pub<M>, BusError> {
    if reliable { bus.reliable_publisher(topic).await } else { bus.publisher(topic).await }
}
