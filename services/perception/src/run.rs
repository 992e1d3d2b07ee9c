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
use bus::{Bus, Drops, Stop, Throttled, latest, wait_stop};
use clap::ValueEnum;
use protocol::{ArmState, arm, cell};

use crate::args::PerceiveArgs;
use crate::feed::{self, Feed};
use crate::out::{PerceiveOut, lock};
use crate::{PerceiveParams, ScenarioSource};

/// The perception service.
pub async fn run(args: PerceiveArgs, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let s = scenario::catalog::load(&args.common.scenario)?;
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let mut source = ScenarioSource::of(&s, &setup).map_err(|e| anyhow!(e))?;
    crate::args::camera_flags(&args, &s, &mut source)?;
    let feed = feed::choose(&args, &s, &mut source)?;
    let c = bus.cell().to_string();
    if !(args.image_rate_hz.is_finite() && args.image_rate_hz >= 0.0) {
        return Err(anyhow!("--image-rate-hz {} must be a rate in Hz (0: never)", args.image_rate_hz));
    }
    let initial = PerceiveParams { obstacle_rate_hz: args.obstacle_rate_hz };
    initial.validate().map_err(|e| anyhow!("--obstacle-rate-hz: {e}"))?;
    let params = Arc::new(Mutex::new(initial));
    let _params_task = bus::serve_params(&bus, "perceive", params.clone(), PerceiveParams::validate).await?;
    // Lockstep: nothing may be lost on the way to any subscriber (a recorder replays it).
    let lockstep = args.common.lockstep;
    let (obstacles_pub, skeleton_pub, mut target_pubs) = if lockstep {
        (
            bus.reliable_publisher(&cell::OBSTACLES.topic(&c)).await?,
            bus.reliable_publisher(&cell::SKELETON.topic(&c)).await?,
            Vec::new(),
        )
    } else {
        (bus.publisher(&cell::OBSTACLES.topic(&c)).await?, bus.publisher(&cell::SKELETON.topic(&c)).await?, Vec::new())
    };
    let mut target_batches = Vec::new();
    for n in &names {
        let t = arm::TARGET.topic(&c, n);
        target_pubs.push(if lockstep { bus.reliable_publisher(&t).await? } else { bus.publisher(&t).await? });
        target_batches.push(bus::Batcher::new(&bus, &arm::TARGET_BATCH.topic(&c, n), bus::WATCH_PERIOD).await?);
    }
    let out = Arc::new(Mutex::new(PerceiveOut {
        source,
        obstacles_pub,
        skeleton_pub,
        target_pubs,
        target_batches,
        last_obstacles_ns: None,
        now_s: 0.0,
        failed: Throttled::new(),
        image_pub: bus.publisher(&cell::CAMERA_IMAGE.topic(&c)).await?,
        detections_pub: bus.publisher(&cell::CAMERA_DETECTIONS.topic(&c)).await?,
        image_gap_ns: (args.image_rate_hz > 0.0).then(|| (1e9 / args.image_rate_hz) as u64),
        last_image_ns: None,
        frames_published: 0,
        frames_dropped: 0,
        frame_drops: Throttled::new(),
        camera_ended: false,
    }));
    let _feed_task = match feed {
        Feed::Lines(lines, placement) => Some(feed::spawn(lines, placement, out.clone(), stop.clone())),
        Feed::None => None,
    };
    // The clock is the simulator's: perception answers the states of the first arm. The
    // token says "alive" once subscribed: whoever waits for it may publish the first state.
    let clock = arm::STATE.topic(&c, &names[0]);
    let kind = args.source.to_possible_value().map_or_else(String::new, |v| v.get_name().to_string());
    // A camera sees the arms too (its self-filter, the simulated camera's occlusion): it
    // follows every arm's state, in lockstep the state of the same step as the clock's.
    let watch_arms = lock(&out).source.camera().is_some();
    if lockstep {
        let mut states = bus.queue_subscriber(&clock, 256).await?;
        let mut others = Vec::new();
        if watch_arms {
            for n in &names[1..] {
                others.push(bus.queue_subscriber::<ArmState>(&arm::STATE.topic(&c, n), 256).await?);
            }
        }
        let mut newest: Vec<Option<u64>> = vec![None; others.len()];
        let _token = bus.liveliness("perceive").await?;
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
                    lock(&out).source.set_state(i + 1, &other.q_rad);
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
                        lock(&o).source.set_state(i, &st.q_rad);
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
        let _token = bus.liveliness("perceive").await?;
        tracing::info!(scenario = %s.name, source = %kind, lockstep, "perception running");
        wait_stop(stop).await;
        drop(handler);
        drop(watchers);
    }
    let mut o = lock(&out);
    let dropped = o.source.human().map_or(0, |h| h.dropped());
    let (frames, frames_dropped) = o.source.camera().map_or((0, 0), |c| (c.counts().0, c.counts().1));
    tracing::info!(skeletons_not_followed = dropped, frames, frames_dropped, "perception stopped");
    Ok(())
}
