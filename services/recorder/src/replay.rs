//! When a recorded message is due again. Pure: the recording and times in, indices out.
//!
//! - **Recorded timing** ([`Timed`]): message `i` is due `(log_time_i − log_time_0) / speed`
//!   after the replay started; with `loop`, the recording starts over after its last message
//!   (one period longer than its span).
//! - **Lockstep** ([`Lockstep`]): answering the simulator's state stamped `t`, every message
//!   stamped at or before `t` (within [`STAMP_SLACK_NS`], for stamps rounded through seconds)
//!   not yet sent is due; a state sent again (the same stamp: the lockstep simulator repeats a
//!   state until it is answered) gets the last batch again. Stamps are the cell clock's, so a
//!   recording of a lockstep run replays into a lockstep run message for message.

use recording::Recorded;

/// Slack for stamps that went through seconds and back (ns).
pub const STAMP_SLACK_NS: u64 = 1_000;

/// Recorded timing.
#[derive(Debug, Clone)]
pub struct Timed {
    offsets_ns: Vec<u64>,
    speed: f64,
    looping: bool,
    next: usize,
    lap: u64,
    period_ns: u64,
}

impl Timed {
    /// A schedule of `msgs` (in file order) at `speed` (> 0), looping or not.
    pub fn new(msgs: &[Recorded], speed: f64, looping: bool) -> Self {
        let t0 = msgs.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
        let offsets_ns: Vec<u64> = msgs.iter().map(|m| m.log_time_ns.saturating_sub(t0)).collect();
        let span = offsets_ns.iter().copied().max().unwrap_or(0);
        // One mean gap after the last message before the next lap.
        let gap = if msgs.len() > 1 { span / (msgs.len() as u64 - 1) } else { 1_000_000 };
        Self { offsets_ns, speed, looping, next: 0, lap: 0, period_ns: span + gap.max(1) }
    }

    /// Wall time (ns since the replay started) when the next message is due, and its index;
    /// `None` at the end.
    pub fn next_due(&mut self) -> Option<(u64, usize)> {
        if self.next >= self.offsets_ns.len() {
            if !self.looping || self.offsets_ns.is_empty() {
                return None;
            }
            self.next = 0;
            self.lap += 1;
        }
        let at = (self.lap * self.period_ns + self.offsets_ns[self.next]) as f64 / self.speed;
        let i = self.next;
        self.next += 1;
        Some((at as u64, i))
    }
}

/// Lockstep with the simulator's clock.
#[derive(Debug, Clone)]
pub struct Lockstep {
    order: Vec<usize>,
    next: usize,
    last_stamp: Option<u64>,
    last_batch: std::ops::Range<usize>,
}

impl Lockstep {
    /// A schedule of `msgs`, by stamp (file order among equal stamps).
    pub fn new(msgs: &[Recorded]) -> Self {
        let mut order: Vec<usize> = (0..msgs.len()).collect();
        order.sort_by_key(|&i| msgs[i].stamp_ns);
        Self { order, next: 0, last_stamp: None, last_batch: 0..0 }
    }

    /// The messages (indices into the recording) answering the state stamped `stamp_ns`.
    pub fn answer(&mut self, stamp_ns: u64, msgs: &[Recorded]) -> &[usize] {
        if self.last_stamp == Some(stamp_ns) {
            return &self.order[self.last_batch.clone()];
        }
        let start = self.next;
        while self.next < self.order.len() && msgs[self.order[self.next]].stamp_ns <= stamp_ns + STAMP_SLACK_NS {
            self.next += 1;
        }
        self.last_stamp = Some(stamp_ns);
        self.last_batch = start..self.next;
        &self.order[start..self.next]
    }

    /// Whether every message was sent.
    pub fn done(&self) -> bool {
        self.next >= self.order.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(log: u64, stamp: u64) -> Recorded {
        Recorded { key: "k".into(), type_name: "veer.TaskTarget", log_time_ns: log, stamp_ns: stamp, bytes: vec![] }
    }

    #[test]
    fn recorded_timing_scales_and_loops() {
        let msgs = [msg(100, 0), msg(300, 0), msg(500, 0)];
        let mut t = Timed::new(&msgs, 2.0, true);
        let due: Vec<(u64, usize)> = (0..5).filter_map(|_| t.next_due()).collect();
        // Offsets 0, 200, 400 at double speed; the second lap starts one gap (200) later.
        assert_eq!(due, [(0, 0), (100, 1), (200, 2), (300, 0), (400, 1)]);
        let mut once = Timed::new(&msgs, 1.0, false);
        assert_eq!((0..4).filter_map(|_| once.next_due()).count(), 3);
    }

    #[test]
    fn lockstep_answers_each_state_with_its_stamps_and_repeats() {
        let msgs = [msg(0, 0), msg(0, 0), msg(0, 2_000_000), msg(0, 4_000_001), msg(0, 6_000_000)];
        let mut l = Lockstep::new(&msgs);
        assert_eq!(l.answer(0, &msgs), [0, 1]);
        assert_eq!(l.answer(0, &msgs), [0, 1], "a repeated state gets the same answer");
        assert_eq!(l.answer(2_000_000, &msgs), [2]);
        assert_eq!(l.answer(4_000_000, &msgs), [3], "1 ns of rounding is within the slack");
        assert!(!l.done());
        assert_eq!(l.answer(8_000_000, &msgs), [4]);
        assert!(l.done());
    }
}
