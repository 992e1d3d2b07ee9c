//! The streams published with every state, put back in stamp order before the bridge sees
//! them.
//!
//! Their batches come from three processes, each on its own clock of ~0.1 s
//! ([`bus::WATCH_PERIOD`]): the simulator's states may arrive a batch ahead of the
//! controller's statuses and perception's targets. The bridge draws a scene frame at a
//! state's stamp with the newest status and target it has, so fed as the batches arrive it
//! would draw a frame with a status up to a batch old, or without the target at all. The
//! merge holds every message until each stream still delivering has reached its stamp (a
//! watermark), then hands them on in stamp order — for one stamp what answers the state
//! (target, command, status, contacts) before the state itself, so that a scene frame drawn
//! at a state shows that state's status and target.
//!
//! A stream silent for [`STALL`] (a service that stopped, or one the cell does not run; at
//! the start, one not heard from within [`STALL`] of the first message) is not waited for,
//! nor one [`LAG_NS`] of stamp time behind the newest (a source on another clock, such as a
//! recording replayed into a live cell): nothing is held longer than that, and what is held
//! stays bounded. A stamp going back (a restarted simulator) first hands on everything
//! held.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use protocol::{ArmCommand, ArmState, Contacts, ControllerStatus, TaskTargetMsg};

/// How long a silent stream is waited for (wall-clock time): three batch periods.
pub(crate) const STALL: Duration = Duration::from_millis(300);

/// How far behind the newest stamp a stream may be and still be waited for (ns): a batch
/// period at 50× real time (a lockstep run that fast has streams this far apart).
pub(crate) const LAG_NS: u64 = 5_000_000_000;

/// One message of a merged stream.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Item {
    /// An arm's task target.
    Target(usize, TaskTargetMsg),
    /// An arm's command.
    Command(usize, ArmCommand),
    /// An arm's controller status.
    Status(usize, ControllerStatus),
    /// The simulator's contacts.
    Contacts(Contacts),
    /// An arm's state.
    State(usize, ArmState),
}

impl Item {
    fn stamp_ns(&self) -> u64 {
        match self {
            Self::State(_, m) => m.stamp_ns,
            Self::Contacts(m) => m.stamp_ns,
            Self::Target(_, m) => m.stamp_ns,
            Self::Command(_, m) => m.stamp_ns,
            Self::Status(_, m) => m.stamp_ns,
        }
    }

    /// Order within one stamp: the state last (it draws the scene).
    fn rank(&self) -> u8 {
        match self {
            Self::Target(..) => 0,
            Self::Command(..) => 1,
            Self::Status(..) => 2,
            Self::Contacts(_) => 3,
            Self::State(..) => 4,
        }
    }
}

#[derive(Debug, Default)]
struct Stream {
    queue: VecDeque<Item>,
    /// Stamp of the newest message and when it came.
    last: Option<(u64, Instant)>,
}

/// The merge of `streams` streams (each in stamp order, as its publisher sent it).
#[derive(Debug)]
pub(crate) struct Merge {
    streams: Vec<Stream>,
    /// When the first message came (streams not heard from yet are waited for until
    /// [`STALL`] after it).
    first: Option<Instant>,
}

impl Merge {
    /// A merge of `streams` streams, numbered from 0.
    pub(crate) fn new(streams: usize) -> Self {
        Self { streams: (0..streams).map(|_| Stream::default()).collect(), first: None }
    }

    /// `item` of stream `stream` came at `now`; a stamp before the stream's last hands
    /// everything held to `out` first.
    pub(crate) fn push(&mut self, stream: usize, item: Item, now: Instant, out: impl FnMut(Item)) {
        let stamp = item.stamp_ns();
        if self.streams[stream].last.is_some_and(|(l, _)| stamp < l) {
            self.drain(out);
            for s in &mut self.streams {
                s.last = None;
            }
            self.first = None;
        }
        self.first.get_or_insert(now);
        let s = &mut self.streams[stream];
        s.queue.push_back(item);
        s.last = Some((stamp, now));
    }

    /// Hand to `out`, in stamp order, every message held up to the watermark at `now`: the
    /// oldest newest stamp of the streams that delivered within [`STALL`]. Whether any was.
    pub(crate) fn release(&mut self, now: Instant, mut out: impl FnMut(Item)) -> bool {
        let starting = self.first.is_some_and(|f| now.saturating_duration_since(f) < STALL);
        if starting && self.streams.iter().any(|s| s.last.is_none()) {
            return false;
        }
        let live = || {
            self.streams
                .iter()
                .filter_map(|s| s.last)
                .filter(|&(_, at)| now.saturating_duration_since(at) < STALL)
                .map(|(stamp, _)| stamp)
        };
        let newest = live().max().unwrap_or(0);
        let watermark = live().filter(|&s| s.saturating_add(LAG_NS) >= newest).min();
        let mut any = false;
        // No stream live: everything held goes.
        let limit = watermark.unwrap_or(u64::MAX);
        while let Some(k) = self.next(limit) {
            if let Some(item) = self.streams[k].queue.pop_front() {
                out(item);
                any = true;
            }
        }
        any
    }

    /// Hand on everything held, in stamp order (the bridge's end).
    pub(crate) fn drain(&mut self, mut out: impl FnMut(Item)) {
        while let Some(k) = self.next(u64::MAX) {
            if let Some(item) = self.streams[k].queue.pop_front() {
                out(item);
            }
        }
    }

    /// The stream whose head comes first, if its stamp is at most `limit`.
    fn next(&self, limit: u64) -> Option<usize> {
        self.streams
            .iter()
            .enumerate()
            .filter_map(|(k, s)| s.queue.front().map(|i| (k, (i.stamp_ns(), i.rank()))))
            .filter(|&(_, (stamp, _))| stamp <= limit)
            .min_by_key(|&(k, key)| (key, k))
            .map(|(k, _)| k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::SCHEMA_VERSION;

    fn state(stamp_ns: u64) -> Item {
        Item::State(
            0,
            ArmState {
                version: SCHEMA_VERSION,
                seq: stamp_ns,
                stamp_ns,
                q_rad: vec![0.0],
                qd_rad_s: vec![0.0],
                tau_nm: vec![0.0],
                bumpers: vec![],
                contact_points_m: vec![],
                held: false,
            },
        )
    }

    fn command(stamp_ns: u64) -> Item {
        Item::Command(
            0,
            ArmCommand {
                version: SCHEMA_VERSION,
                seq: stamp_ns,
                stamp_ns,
                mode: protocol::CommandMode::Velocity,
                values: vec![0.0],
            },
        )
    }

    fn stamps(items: &[Item]) -> Vec<(u64, u8)> {
        items.iter().map(|i| (i.stamp_ns(), i.rank())).collect()
    }

    #[test]
    fn a_stream_ahead_waits_for_the_others_and_a_state_comes_after_what_answers_it() {
        let t0 = Instant::now();
        let mut m = Merge::new(2);
        let mut out = Vec::new();
        // A batch of states 1..=5 arrives before any command.
        for s in 1..=5 {
            m.push(0, state(s), t0, |i| out.push(i));
        }
        m.push(1, command(1), t0, |i| out.push(i));
        m.push(1, command(2), t0, |i| out.push(i));
        assert!(m.release(t0, |i| out.push(i)));
        assert_eq!(stamps(&out), [(1, 1), (1, 4), (2, 1), (2, 4)], "up to the commands' newest stamp");
        out.clear();
        // The commands' stream goes silent: after STALL the states are not held for it.
        assert!(!m.release(t0 + STALL / 2, |i| out.push(i)));
        assert!(m.release(t0 + STALL, |i| out.push(i)));
        assert_eq!(stamps(&out), [(3, 4), (4, 4), (5, 4)]);
    }

    #[test]
    fn at_the_start_a_stream_not_heard_from_is_waited_for_a_while() {
        let t0 = Instant::now();
        let mut m = Merge::new(2);
        let mut out = Vec::new();
        m.push(0, state(1), t0, |i| out.push(i));
        assert!(!m.release(t0 + STALL / 2, |i| out.push(i)), "the commands may still come");
        assert!(m.release(t0 + STALL, |i| out.push(i)), "no commands in this cell");
        assert_eq!(stamps(&out), [(1, 4)]);
    }

    #[test]
    fn a_stream_on_another_clock_is_not_waited_for() {
        let t0 = Instant::now();
        let mut m = Merge::new(2);
        let mut out = Vec::new();
        // Commands stamped a minute behind the states (a replayed recording).
        m.push(1, command(1), t0, |i| out.push(i));
        for s in 0..3 {
            m.push(0, state(60_000_000_000 + s), t0, |i| out.push(i));
        }
        assert!(m.release(t0, |i| out.push(i)));
        assert_eq!(out.len(), 4, "nothing held for the lagging stream");
        // Within the lag it is waited for.
        out.clear();
        m.push(1, command(60_000_000_000 - LAG_NS + 20), t0, |i| out.push(i));
        m.push(0, state(60_000_000_010), t0, |i| out.push(i));
        assert!(m.release(t0, |i| out.push(i)));
        assert_eq!(stamps(&out), [(60_000_000_000 - LAG_NS + 20, 1)], "the state waits");
    }

    #[test]
    fn a_stamp_going_back_hands_on_what_was_held_first() {
        let t0 = Instant::now();
        let mut m = Merge::new(2);
        let mut out = Vec::new();
        m.push(0, state(10), t0, |i| out.push(i));
        m.push(1, command(9), t0, |i| out.push(i));
        assert!(m.release(t0, |i| out.push(i)));
        assert_eq!(stamps(&out), [(9, 1)], "the state at 10 waits for a command at 10");
        // The simulator restarted: its stamps begin again.
        m.push(0, state(1), t0, |i| out.push(i));
        assert_eq!(stamps(&out), [(9, 1), (10, 4)], "the old run's state first");
        let mut rest = Vec::new();
        m.drain(|i| rest.push(i));
        assert_eq!(stamps(&rest), [(1, 4)]);
    }
}
