//! `veer ros2` on the bus: one Zenoh session for both sides — rmw_zenoh's keys, tokens and
//! attachments towards ROS, veer's topics towards the controller and perception.
//!
//! Joint states are handled in their subscription callback (decode, check, publish the
//! state: no queue), commands in theirs (convert, publish the ROS command); a thread ticks
//! the watchdog every control period. A sample without rmw_zenoh's attachment is dropped, as
//! ROS subscribers drop it; one that does not decode as CDR is dropped; both counted, and a
//! type hash other than veer's (another ROS distribution) is logged once and still read.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use bus::{Bus, ForeignPub, Stop, Throttled, stopped};
use protocol::{arm, cell};
use ros2::msg::{Float64MultiArray, Header, JointState, JointTrajectory, MarkerArray, Time};
use ros2::names::{self, Kind, Node, Qos};
use ros2::{Attachment, Gid, RosMessage, TypeDesc};

use crate::args::{Plan, Ros2Args};
use crate::latency::Latency;
use crate::markers::MarkerScene;
use crate::{Event, GatewayCore, Interface, RosCommand, ros_token};

/// Counts of samples dropped before they reached the core.
#[derive(Default)]
struct Dropped {
    no_attachment: AtomicU64,
    bad_attachment: AtomicU64,
    bad_cdr: AtomicU64,
}

/// One ROS publisher: its key's publisher, its GID and sequence numbers, a buffer.
struct RosPub {
    publisher: ForeignPub,
    gid: Gid,
    seq: AtomicI64,
}

impl RosPub {
    async fn declare(
        bus: &Bus,
        node: &Node,
        id: u32,
        topic: &str,
        ty: &'static TypeDesc,
        tokens: &mut Vec<bus::ForeignToken>,
    ) -> anyhow::Result<Self> {
        let key = names::data_key(node.domain, topic, ty);
        let publisher = bus.foreign_publisher(&key).await?;
        let token = node.endpoint_token(id, Kind::Publisher, topic, ty, Qos::DEFAULT);
        tokens.push(bus.foreign_token(&token).await?);
        Ok(Self { publisher, gid: names::gid(&token), seq: AtomicI64::new(0) })
    }

    fn put<M: RosMessage>(&self, msg: &M, buf: &mut Vec<u8>) -> Result<(), bus::BusError> {
        ros2::encode_into(msg, buf);
        let att = Attachment {
            sequence_number: self.seq.fetch_add(1, Ordering::Relaxed) + 1,
            source_timestamp_ns: wall_ns(),
            gid: self.gid,
        };
        self.publisher.put_blocking(buf, &att.encode())
    }
}

/// Now on the wall clock as a ROS stamp (ROS time is the system clock).
fn wall_stamp() -> Time {
    Time::from_ns(i128::from(wall_ns()))
}

fn wall_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

fn send(p: &RosPub, cmd: &RosCommand, buf: &mut Vec<u8>) -> Result<(), bus::BusError> {
    match cmd {
        RosCommand::Array(m) => p.put::<Float64MultiArray>(m, buf),
        RosCommand::Trajectory(m) => p.put::<JointTrajectory>(m, buf),
    }
}

fn log_event(arm: &str, e: &Event) {
    match e {
        Event::Held => tracing::warn!(%arm, "no veer command for 3 periods: holding the arm"),
        Event::Resumed => tracing::info!(%arm, "veer commands back: resuming"),
        Event::StatesStale { age_s } => {
            tracing::warn!(%arm, age_ms = age_s * 1e3, "no joint state: the task stops, the arm is held")
        }
        Event::StatesBack => tracing::info!(%arm, "joint states back: the task resumes"),
        Event::ClockRestarted => {
            tracing::warn!(%arm, "the robot's clock went back (its driver restarted?): cell time goes on")
        }
    }
}

/// The gateway until `stop` (or `--duration-s`).
pub async fn run(args: Ros2Args, plan: Plan, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let Plan { s, setup, interface, domain, routes, namespace, params } = plan;
    let gravity: Vec<Option<crate::core::Gravity>> = setup
        .models
        .iter()
        .map(|m| {
            let model = m.clone();
            let mut data = sim::kinematics::ArmData::new(&model);
            let g: crate::core::Gravity = Box::new(move |q: &[f64]| {
                model.forward_kinematics(&mut data, q);
                model.update_inertias(&mut data);
                model.gravity_torques(&mut data);
                data.tau.iter().copied().collect()
            });
            Some(g)
        })
        .collect();
    let arms = setup.models.iter().map(|m| (m.name.clone(), m.joint_names().map(str::to_string).collect())).collect();
    let core = Arc::new(Mutex::new(GatewayCore::new(params.clone(), interface, arms, gravity)));

    // The ROS node and its endpoints (entity ids from one counter, as rmw_zenoh's).
    let node = Node { domain, zid: bus.zid(), id: 0, namespace, name: args.node.clone() };
    let mut tokens = vec![bus.foreign_token(&node.token()).await?];
    let mut next_id = 1u32;
    let cmd_ty: &'static TypeDesc =
        if interface == Interface::Trajectory { JointTrajectory::DESC } else { Float64MultiArray::DESC };
    let mut ros_pubs = Vec::new();
    for r in &routes {
        ros_pubs.push(RosPub::declare(&bus, &node, next_id, &r.commands, cmd_ty, &mut tokens).await?);
        next_id += 1;
    }
    let ros_pubs = Arc::new(ros_pubs);
    // Out to ROS tools: what veer commands, and what it sees.
    let mut commanded_pubs = Vec::new();
    for r in &routes {
        let topic = format!("/veer/{}/command_joint_states", ros_token(&r.arm));
        commanded_pubs.push(RosPub::declare(&bus, &node, next_id, &topic, JointState::DESC, &mut tokens).await?);
        next_id += 1;
    }
    let commanded_pubs = Arc::new(commanded_pubs);
    let markers_pub = if args.markers_rate_hz > 0.0 {
        let p = RosPub::declare(&bus, &node, next_id, "/veer/markers", MarkerArray::DESC, &mut tokens).await?;
        next_id += 1;
        Some(p)
    } else {
        None
    };

    // veer's side: the states (and their batches for watchers), the commands.
    let c = bus.cell().to_string();
    let mut state_pubs = Vec::new();
    let mut batches = Vec::new();
    for r in &routes {
        state_pubs.push(bus.publisher(&arm::STATE.topic(&c, &r.arm)).await?);
        batches.push(bus::Batcher::new(&bus, &arm::STATE_BATCH.topic(&c, &r.arm), bus::WATCH_PERIOD).await?);
    }
    let state_pubs = Arc::new(state_pubs);
    let batches = Arc::new(batches);
    let _health = bus.liveliness(protocol::Service::Sim).await?;

    let dropped = Arc::new(Dropped::default());
    let latency = Arc::new(Mutex::new(Latency::new(routes.len())));
    let started = Instant::now();
    let now_ns = move || u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);

    // Joint states: one subscription per topic, for every arm reading it.
    let mut by_topic: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, r) in routes.iter().enumerate() {
        by_topic.entry(r.joint_states.clone()).or_default().push(i);
    }
    let mut subs = Vec::new();
    for (topic, arms_here) in by_topic {
        let key = names::data_key_any_hash(domain, &topic, JointState::DESC);
        tokens.push(
            bus.foreign_token(&node.endpoint_token(
                next_id,
                Kind::Subscription,
                &topic,
                JointState::DESC,
                Qos::DEFAULT,
            ))
            .await?,
        );
        next_id += 1;
        let (core, state_pubs, batches, dropped) = (core.clone(), state_pubs.clone(), batches.clone(), dropped.clone());
        let latency = latency.clone();
        let names_here: Vec<String> = arms_here.iter().map(|&a| routes[a].arm.clone()).collect();
        let expected = JointState::DESC.rihs01();
        let warned_hash = std::sync::atomic::AtomicBool::new(false);
        let warn = Mutex::new((Throttled::new(), Throttled::new()));
        let topic_log = topic.clone();
        subs.push(
            bus.on_foreign(&key, move |sample| {
                let (now, received) = (now_ns(), Instant::now());
                let Some(att) = sample.attachment else {
                    dropped.no_attachment.fetch_add(1, Ordering::Relaxed);
                    return;
                };
                if Attachment::decode(att).is_err() {
                    dropped.bad_attachment.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                if let Some(h) = names::hash_of_key(sample.key)
                    && h != expected
                    && !warned_hash.swap(true, Ordering::Relaxed)
                {
                    tracing::warn!(topic = %topic_log, theirs = h, ours = %expected, "JointState type hash differs (another ROS distribution?): reading it as veer's");
                }
                let js = match ros2::decode::<JointState>(sample.payload) {
                    Ok(js) => js,
                    Err(e) => {
                        dropped.bad_cdr.fetch_add(1, Ordering::Relaxed);
                        if let Ok(mut w) = warn.lock() {
                            w.0.warn(|n| tracing::warn!(topic = %topic_log, suppressed = n, "joint state dropped: {e}"));
                        }
                        return;
                    }
                };
                let Ok(mut core) = core.lock() else { return };
                for (&a, name) in arms_here.iter().zip(&names_here) {
                    match core.joint_state(a, &js, now) {
                        Ok((state, event)) => {
                            if let Some(e) = event {
                                log_event(name, &e);
                            }
                            if let Some(st) = state {
                                if let Err(e) = state_pubs[a].put_blocking(&st) {
                                    tracing::warn!(arm = %name, "cannot publish the state: {e}");
                                }
                                if let Ok(mut l) = latency.lock() {
                                    l.state(a, st.seq, received, Instant::now());
                                }
                                batches[a].push(st);
                            }
                        }
                        Err(e) => {
                            if let Ok(mut w) = warn.lock() {
                                w.1.warn(|n| tracing::warn!(arm = %name, suppressed = n, "joint state refused: {e}"));
                            }
                        }
                    }
                }
            })
            .await?,
        );
    }

    // veer's commands → the ROS commands, in the subscription callback.
    let mut handlers = Vec::new();
    for (i, r) in routes.iter().enumerate() {
        let (core, ros_pubs, commanded_pubs) = (core.clone(), ros_pubs.clone(), commanded_pubs.clone());
        let latency = latency.clone();
        let name = r.arm.clone();
        let mut buf = Vec::with_capacity(256);
        let mut refused = Throttled::new();
        handlers.push(
            bus.on_control(&arm::COMMAND.topic(&c, &r.arm), move |cmd, _drops| {
                let received = Instant::now();
                // Sent with the core held, so that a hold of the watchdog and a command never
                // pass each other.
                let Ok(mut core) = core.lock() else { return };
                let out = (core.command(i, &cmd, now_ns()), core.commanded(i, &cmd, wall_stamp()));
                match out {
                    (Ok((ros_cmd, event)), commanded) => {
                        if let Some(e) = event {
                            log_event(&name, &e);
                        }
                        if let Err(e) = send(&ros_pubs[i], &ros_cmd, &mut buf) {
                            tracing::warn!(arm = %name, "cannot publish the ROS command: {e}");
                        }
                        drop(core);
                        if let Ok(mut l) = latency.lock() {
                            l.command(i, cmd.seq, received, Instant::now());
                        }
                        if let Err(e) = commanded_pubs[i].put(&commanded, &mut buf) {
                            tracing::warn!(arm = %name, "cannot publish the commanded joint state: {e}");
                        }
                    }
                    (Err(e), _) => {
                        refused.warn(|n| tracing::warn!(arm = %name, suppressed = n, "veer command refused: {e}"))
                    }
                }
            })
            .await?,
        );
    }
    tracing::info!(
        scenario = %s.name,
        domain,
        %interface,
        routes = ?routes.iter().map(|r| format!("{}: {} → {}", r.arm, r.joint_states, r.commands)).collect::<Vec<_>>(),
        node = %node.name,
        "ROS 2 gateway running"
    );

    // What the markers show: perception's obstacles and the controllers' statuses (newest).
    let mut obstacle_sub = bus.subscriber(&cell::OBSTACLES.topic(&c)).await?;
    let mut status_subs = Vec::new();
    for r in &routes {
        status_subs.push(bus.subscriber(&arm::STATUS.topic(&c, &r.arm)).await?);
    }
    let mut scene = MarkerScene::new(&setup.models, s.controller.d_m_m, s.controller.d_i_m);
    let marker_every = if args.markers_rate_hz > 0.0 {
        ((s.control_rate_hz / args.markers_rate_hz).round() as u64).max(1)
    } else {
        u64::MAX
    };
    let frame = args.frame.clone();

    // The watchdog, every control period.
    let period = Duration::from_secs_f64(params.period_s);
    let arm_names: Vec<String> = routes.iter().map(|r| r.arm.clone()).collect();
    let deadline = args.duration_s.map(|d| started + Duration::from_secs_f64(d));
    let (tick_core, tick_pubs) = (core.clone(), ros_pubs.clone());
    tokio::task::spawn_blocking(move || {
        let (mut out, mut events, mut buf) = (Vec::new(), Vec::new(), Vec::with_capacity(256));
        let (mut obstacles, mut statuses) = (None, vec![None; status_subs.len()]);
        let mut ticks = 0u64;
        let mut next = Instant::now();
        while !stopped(&stop) && deadline.is_none_or(|d| Instant::now() < d) {
            next += period;
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            } else {
                next = Instant::now();
            }
            out.clear();
            events.clear();
            if let Ok(mut core) = tick_core.lock() {
                core.tick(now_ns(), &mut out, &mut events);
                // Sent with the core held (a command cannot slip in between).
                for (a, cmd) in &out {
                    if let Err(e) = send(&tick_pubs[*a], cmd, &mut buf) {
                        tracing::warn!(arm = %arm_names[*a], "cannot publish the hold command: {e}");
                    }
                }
            }
            for (a, e) in &events {
                log_event(&arm_names[*a], e);
            }
            ticks += 1;
            if let Some(p) = &markers_pub
                && ticks.is_multiple_of(marker_every)
            {
                if let Some(o) = obstacle_sub.try_next() {
                    obstacles = Some(o);
                }
                for (st, sub) in statuses.iter_mut().zip(&mut status_subs) {
                    if let Some(s) = sub.try_next() {
                        *st = Some(s);
                    }
                }
                let qs: Vec<Option<Vec<f64>>> = match tick_core.lock() {
                    Ok(core) => (0..arm_names.len()).map(|a| core.q(a).map(<[f64]>::to_vec)).collect(),
                    Err(_) => continue,
                };
                let header = Header { stamp: wall_stamp(), frame_id: frame.clone() };
                let markers = scene.build(&header, &qs, obstacles.as_ref(), &statuses);
                if let Err(e) = p.put(&markers, &mut buf) {
                    tracing::warn!("cannot publish the markers: {e}");
                }
            }
        }
    })
    .await
    .context("gateway watchdog thread")?;
    drop(handlers);
    drop(subs);
    // The robot's controller keeps the last command: hold every arm on the way out.
    let mut out = Vec::new();
    if let Ok(mut core) = core.lock() {
        core.stop_holds(&mut out);
    }
    let mut buf = Vec::new();
    for (a, cmd) in &out {
        match send(&ros_pubs[*a], cmd, &mut buf) {
            Ok(()) => tracing::info!(arm = %routes[*a].arm, "stopping: the arm is held"),
            Err(e) => tracing::warn!(arm = %routes[*a].arm, "stopping: cannot publish the hold: {e}"),
        }
    }
    for b in batches.iter() {
        b.flush();
    }
    let counts = core.lock().map(|c| c.counts()).unwrap_or_default();
    tracing::info!(
        states = counts.states,
        commands = counts.commands,
        holds = counts.holds,
        stops = counts.stops,
        refused_states = counts.refused_states,
        refused_commands = counts.refused_commands,
        no_attachment = dropped.no_attachment.load(Ordering::Relaxed),
        bad_attachment = dropped.bad_attachment.load(Ordering::Relaxed),
        bad_cdr = dropped.bad_cdr.load(Ordering::Relaxed),
        "ROS 2 gateway stopped"
    );
    drop(tokens);
    if let Some(path) = &args.latency_out
        && let Ok(l) = latency.lock()
    {
        l.write(path)?;
    }
    Ok(())
}
