//! What the simulator says about its watchdog: the first hold of a quiet arm and its
//! release are reported as they happen; further holds within [`STORM_WINDOW_S`] of
//! simulated time from it are counted and reported once, at the window's end ("held 14
//! times in the last 1.0 s", the first included), so a machine that stalls often gives at
//! most three lines a second, not a pair of lines per hold. A hold that lasts (a cut link)
//! is one hold line and one resume line, however long; inside a window, the first hold that
//! lasts [`LONG_HOLD_S`] is reported then ([`HoldEvent::Long`]), not at the window's end, so a
//! cut just after a short stall still shows within a tenth of a second. Pure: the caller logs
//! the [`HoldEvent`]s.

/// Window of a hold storm (s of simulated time).
pub const STORM_WINDOW_S: f64 = 1.0;

/// A hold inside a storm window that lasts this long (s of simulated time) is reported at
/// once: one such report per window at most.
pub const LONG_HOLD_S: f64 = 0.1;

/// Something to report about an arm's watchdog.
#[derive(Debug, Clone, PartialEq)]
pub enum HoldEvent {
    /// The arm is held (no command for the watchdog's periods).
    Held {
        /// Arm index.
        arm: usize,
    },
    /// Commands came back: the arm moves again.
    Resumed {
        /// Arm index.
        arm: usize,
    },
    /// A hold inside a window, not reported when it began, has lasted [`LONG_HOLD_S`].
    Long {
        /// Arm index.
        arm: usize,
        /// How long the arm has been held (s of simulated time).
        held_s: f64,
    },
    /// More holds than the first within the window.
    Storm {
        /// Arm index.
        arm: usize,
        /// Holds in the window, the first included.
        holds: u32,
        /// Length of the window (s of simulated time).
        window_s: f64,
        /// Whether the arm is held at the end of it.
        held_now: bool,
    },
}

#[derive(Debug, Clone, Default)]
struct Arm {
    held: bool,
    /// When the current (or last) hold began (s).
    held_since_s: f64,
    /// Whether the current hold was reported (as it began, as a long hold or by a storm line).
    this_reported: bool,
    /// Whether the window has had its long-hold report.
    long_in_window: bool,
    /// Start of the current window (s), while holds are being counted.
    window_start_s: Option<f64>,
    /// Holds in the window.
    in_window: u32,
    /// Of them, those reported one by one (the window's first, when it opened it).
    reported: u32,
    /// Holds since start.
    total: u64,
}

/// The holds of every arm.
#[derive(Debug, Clone)]
pub struct Holds {
    arms: Vec<Arm>,
    /// Holds since start, all arms.
    pub total: u64,
}

impl Holds {
    /// Holds of arm `arm` since start (0 for an arm that does not exist).
    pub fn of(&self, arm: usize) -> u64 {
        self.arms.get(arm).map_or(0, |a| a.total)
    }

    /// For `arms` arms, none held.
    pub fn new(arms: usize) -> Self {
        Self { arms: vec![Arm::default(); arms], total: 0 }
    }

    /// The arms' held flags at simulated time `t_s`; `emit` gets what to report.
    pub fn update(&mut self, t_s: f64, held: impl Fn(usize) -> bool, mut emit: impl FnMut(HoldEvent)) {
        for (a, arm) in self.arms.iter_mut().enumerate() {
            let now = held(a);
            if now != arm.held {
                arm.held = now;
                if now {
                    self.total += 1;
                    arm.total += 1;
                    arm.held_since_s = t_s;
                    arm.this_reported = arm.window_start_s.is_none();
                    if arm.this_reported {
                        emit(HoldEvent::Held { arm: a });
                        arm.window_start_s = Some(t_s);
                        (arm.in_window, arm.reported) = (1, 1);
                    } else {
                        arm.in_window += 1;
                    }
                } else if arm.in_window == arm.reported {
                    // Every hold of the window so far was reported: so is its end.
                    emit(HoldEvent::Resumed { arm: a });
                }
            } else if now && !arm.this_reported && !arm.long_in_window && t_s - arm.held_since_s >= LONG_HOLD_S {
                emit(HoldEvent::Long { arm: a, held_s: t_s - arm.held_since_s });
                arm.this_reported = true;
                arm.long_in_window = true;
                arm.reported += 1;
            }
            if let Some(start) = arm.window_start_s
                && t_s - start >= STORM_WINDOW_S
            {
                if arm.in_window > arm.reported {
                    emit(HoldEvent::Storm { arm: a, holds: arm.in_window, window_s: t_s - start, held_now: now });
                }
                // A hold still on keeps the window going (its end is reported when it
                // comes); otherwise the next hold is reported at once again.
                arm.window_start_s = now.then_some(t_s);
                (arm.in_window, arm.reported) = (0, 0);
                // A hold still on was reported: as it began, as a long hold, or just now.
                arm.this_reported = true;
                arm.long_in_window = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(steps: &[(f64, bool)]) -> Vec<HoldEvent> {
        let mut h = Holds::new(1);
        let mut out = Vec::new();
        for &(t, held) in steps {
            h.update(t, |_| held, |e| out.push(e));
        }
        out
    }

    #[test]
    fn a_long_hold_is_one_hold_and_one_resume() {
        let ev = run(&[(0.0, true), (1.5, true), (7.0, true), (15.0, false), (20.0, false)]);
        let mut h = Holds::new(2);
        for (t, held) in [(0.0, true), (1.5, true), (2.0, false), (2.1, true)] {
            h.update(t, |a| a == 1 && held, |_| {});
        }
        assert_eq!((h.of(0), h.of(1), h.total), (0, 2, 2));
        assert_eq!(ev, vec![HoldEvent::Held { arm: 0 }, HoldEvent::Resumed { arm: 0 }]);
    }

    #[test]
    fn a_cut_just_after_a_stall_is_reported_when_it_has_lasted_not_at_the_windows_end() {
        // A 10 ms stall at 0 s, then at 0.02 s a hold of 15 s.
        let mut steps = vec![(0.0, true), (0.01, false), (0.02, true)];
        steps.extend((1..200).map(|k| (0.02 + k as f64 * 0.0025, true)));
        steps.extend([(1.5, true), (15.02, false), (16.0, false)]);
        let ev = run(&steps);
        assert_eq!(ev.len(), 4, "{ev:?}");
        assert_eq!(ev[..2], [HoldEvent::Held { arm: 0 }, HoldEvent::Resumed { arm: 0 }]);
        match ev[2] {
            HoldEvent::Long { arm: 0, held_s } => assert!((LONG_HOLD_S..LONG_HOLD_S + 0.003).contains(&held_s)),
            ref e => panic!("{e:?}"),
        }
        assert_eq!(ev[3], HoldEvent::Resumed { arm: 0 }, "every hold of the window was reported: so is the end");
        // Holds of more than LONG_HOLD_S in a storm: one long report per window, the rest counted.
        let mut steps = Vec::new();
        for k in 0..5 {
            let t0 = k as f64 * 0.18;
            steps.extend([(t0, true), (t0 + 0.05, true), (t0 + 0.12, true), (t0 + 0.15, false)]);
        }
        steps.extend([(1.0, false), (2.5, false)]);
        let ev = run(&steps);
        let longs = ev.iter().filter(|e| matches!(e, HoldEvent::Long { .. })).count();
        assert_eq!(longs, 1, "{ev:?}");
        assert!(matches!(ev.last(), Some(HoldEvent::Storm { holds: 5, held_now: false, .. })), "{ev:?}");
    }

    #[test]
    fn a_lone_hold_is_reported_with_its_release() {
        let ev = run(&[(0.0, false), (0.1, true), (0.2, false), (3.0, false)]);
        assert_eq!(ev, vec![HoldEvent::Held { arm: 0 }, HoldEvent::Resumed { arm: 0 }]);
    }

    #[test]
    fn a_storm_is_one_line_per_window() {
        // 14 holds in 1 s (every 70 ms, 35 ms each), then quiet.
        let mut steps = Vec::new();
        for k in 0..14 {
            steps.push((k as f64 * 0.07, true));
            steps.push((k as f64 * 0.07 + 0.035, false));
        }
        steps.push((1.0, false));
        steps.push((2.5, false));
        let ev = run(&steps);
        assert_eq!(ev.len(), 3, "{ev:?}");
        assert_eq!(ev[0], HoldEvent::Held { arm: 0 });
        assert_eq!(ev[1], HoldEvent::Resumed { arm: 0 }, "the first hold's release, before the second hold");
        match &ev[2] {
            HoldEvent::Storm { holds, held_now, window_s, .. } => {
                assert_eq!(*holds, 14);
                assert!(!held_now);
                assert!((window_s - 1.0).abs() < 1e-9);
            }
            e => panic!("{e:?}"),
        }
        // And later a lone hold is reported again.
        let mut later = steps.clone();
        later.push((5.0, true));
        assert_eq!(run(&later).last(), Some(&HoldEvent::Held { arm: 0 }));
    }
}
