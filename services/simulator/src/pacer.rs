//! The real-time loop's clock: absolute deadlines one period apart (so periods do not
//! drift), a sleep to each, and — for the simulator — after a stall of the machine (woken
//! more than a period late) the schedule slipped to now instead of stepping in a burst to
//! catch up, which would leave the controller no time to answer and trip the watchdog. The
//! simulator's real-time loop and the benchmarks pace with it (the benchmarks without
//! slipping: a stall shows in what they measure).

use std::time::{Duration, Instant};

/// What to do when woken more than a period late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterStall {
    /// Slip the schedule: the next deadline is a period after now (the simulator).
    Slip,
    /// Keep it: the next deadlines are the ones planned (a benchmark's).
    Keep,
}

/// Deadlines one period apart from the pacer's start.
#[derive(Debug, Clone)]
pub struct Pacer {
    next: Instant,
    after_stall: AfterStall,
    late_periods: u64,
    slipped: Duration,
}

impl Pacer {
    /// A pacer whose first deadline is a period from now.
    pub fn new(after_stall: AfterStall) -> Self {
        Self { next: Instant::now(), after_stall, late_periods: 0, slipped: Duration::ZERO }
    }

    /// Sleep to the next deadline, `period` after the last; how late the thread woke. Woken
    /// more than a period late, the period counts as late ([`Self::late_periods`]) and, with
    /// [`AfterStall::Slip`], the schedule slips by the lateness ([`Self::slipped`]).
    pub fn wait(&mut self, period: Duration) -> Duration {
        self.next += period;
        sleep_until(self.next);
        let now = Instant::now();
        let late = now.saturating_duration_since(self.next);
        if late > period {
            self.late_periods += 1;
            if self.after_stall == AfterStall::Slip {
                self.slipped += late;
                self.next = now;
            }
        }
        late
    }

    /// The deadline slept to last (the start of the current period).
    pub fn deadline(&self) -> Instant {
        self.next
    }

    /// Periods woken more than a period late so far.
    pub fn late_periods(&self) -> u64 {
        self.late_periods
    }

    /// The time the schedule slipped so far.
    pub fn slipped(&self) -> Duration {
        self.slipped
    }
}

/// Sleep until `t` (at once when it passed).
pub fn sleep_until(t: Instant) {
    if let Some(d) = t.checked_duration_since(Instant::now()) {
        std::thread::sleep(d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_slips_the_schedule_or_keeps_it() {
        let period = Duration::from_millis(2);
        for (after, slips) in [(AfterStall::Slip, true), (AfterStall::Keep, false)] {
            let mut p = Pacer::new(after);
            let planned = p.deadline() + period * 2;
            std::thread::sleep(period * 5);
            let late = p.wait(period);
            assert!(late > period, "{late:?}");
            assert_eq!(p.late_periods(), 1);
            assert_eq!(p.slipped() > Duration::ZERO, slips);
            p.wait(period);
            // Kept: the second deadline is the planned one (passed: no sleep); slipped: a
            // period after the late wake-up.
            assert_eq!(p.deadline() == planned, !slips);
        }
    }
}
