//! Perception on the bus (`veer perceive`): the scenario source answers the simulator's
//! clock (the states of the first arm) with obstacles, at most at `obstacle_rate_hz` in real
//! time and every state in lockstep, and with every arm's task target at every state.

use std::sync::{Arc, Mutex};

use anyhow::anyhow;
use bus::{Bus, Drops, Pub, ServiceArgs, Stop, Throttled, latest, wait_stop};
use clap::Args;
use protocol::{ArmState, ObstacleSet, TaskTargetMsg, arm, cell};

use crate::{PerceiveParams, ScenarioSource};

/// `veer perceive`.
#[derive(Debug, Clone, Args)]
pub struct PerceiveArgs {
    /// The flags every scenario-driven service takes.
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Obstacle publication rate in real time (Hz); targets follow every state.
    #[arg(long, default_value_t = 30.0)]
    pub obstacle_rate_hz: f64,
}

/// The perception service (scenario source).
pub async fn run(args: PerceiveArgs, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let s = scenario::catalog::load(&args.common.scenario)?;
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let source = ScenarioSource::of(&setup);
    let c = bus.cell().to_string();
    let initial = PerceiveParams { obstacle_rate_hz: args.obstacle_rate_hz };
    initial.validate().map_err(|e| anyhow!("--obstacle-rate-hz: {e}"))?;
    let params = Arc::new(Mutex::new(initial));
    let _params_task = bus::serve_params(&bus, "perceive", params.clone(), PerceiveParams::validate).await?;
    let obstacles_pub = bus.publisher(&cell::OBSTACLES.topic(&c)).await?;
    let mut target_pubs = Vec::new();
    for n in &names {
        target_pubs.push(bus.publisher(&arm::TARGET.topic(&c, n)).await?);
    }
    let mut out = PerceiveOut { source, obstacles_pub, target_pubs, last_obstacles_ns: None, failed: Throttled::new() };
    // The clock is the simulator's: perception answers the states of the first arm. The
    // token says "alive" once subscribed: whoever waits for it may publish the first state.
    let clock = arm::STATE.topic(&c, &names[0]);
    let lockstep = args.common.lockstep;
    if lockstep {
        let mut states = bus.queue_subscriber(&clock, 256).await?;
        let _token = bus.liveliness("perceive").await?;
        tracing::info!(scenario = %s.name, source = "scenario", lockstep, "perception running");
        loop {
            let state = tokio::select! {
                s = states.next() => match s { Some(s) => s, None => break },
                _ = wait_stop(stop.clone()) => break,
            };
            out.answer(&state, 0);
        }
    } else {
        let handler = bus
            .on_message(&clock, move |state: ArmState, _: &Drops| {
                let gap_ns = (1e9 / latest(&params).obstacle_rate_hz) as u64;
                out.answer(&state, gap_ns);
            })
            .await?;
        let _token = bus.liveliness("perceive").await?;
        tracing::info!(scenario = %s.name, source = "scenario", lockstep, "perception running");
        wait_stop(stop).await;
        drop(handler);
    }
    tracing::info!("perception stopped");
    Ok(())
}

struct PerceiveOut {
    source: ScenarioSource,
    obstacles_pub: Pub<ObstacleSet>,
    target_pubs: Vec<Pub<TaskTargetMsg>>,
    last_obstacles_ns: Option<u64>,
    failed: Throttled,
}

impl PerceiveOut {
    /// Obstacles when `min_gap_ns` passed since the last (or time went back), targets always.
    fn answer(&mut self, state: &ArmState, min_gap_ns: u64) {
        let t = state.stamp_ns as f64 / 1e9;
        let due =
            self.last_obstacles_ns.is_none_or(|l| state.stamp_ns < l || state.stamp_ns.saturating_sub(l) >= min_gap_ns);
        let mut result = Ok(());
        if due {
            result = self.obstacles_pub.put_blocking(&self.source.obstacles(t));
            self.last_obstacles_ns = Some(state.stamp_ns);
        }
        for (a, p) in self.target_pubs.iter().enumerate() {
            result = result.and(p.put_blocking(&self.source.target(a, t)));
        }
        if let Err(e) = result {
            self.failed.warn(|n| tracing::warn!(suppressed = n, "cannot publish: {e}"));
        }
    }
}
