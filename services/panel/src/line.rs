//! The console's words: one status line per arm from two snapshots of its figures, and the
//! summary at exit. Pure functions, tested below.

use std::fmt::Write as _;
use std::time::Duration;

use crate::{ArmFigures, Board};

/// Steps (or states answered) per second between two snapshots `dt_s` apart.
fn rate_hz(prev: u64, now: u64, dt_s: f64) -> f64 {
    if dt_s > 0.0 { now.saturating_sub(prev) as f64 / dt_s } else { 0.0 }
}

/// `d 0.132 m (link 5, obstacle)`, or `clear` without a critical point (nothing within
/// `d_i`).
fn distance(out: &mut String, d_m: f64, link: Option<u16>, avoided: &str) {
    if !d_m.is_finite() {
        out.push_str("  clear");
        return;
    }
    let _ = write!(out, "  d {d_m:.3} m");
    match (link, avoided.is_empty()) {
        (Some(l), false) => _ = write!(out, " (link {l}, {avoided})"),
        (Some(l), true) => _ = write!(out, " (link {l})"),
        (None, false) => _ = write!(out, " ({avoided})"),
        (None, true) => {}
    }
}

/// The paper's name of each method's activation (ControllerStatus's `activation`).
fn activation_symbol(method: &str) -> &'static str {
    match method {
        "EX" | "AP" => "α_v",
        "PT" => "λ",
        "VF" => "α_f",
        "TF" => "α_t",
        _ => "",
    }
}

/// The status line of arm `name` (padded to `width`): `now` against `prev`, taken `dt_s`
/// earlier. Most telling first (a narrow terminal cuts the end): rate achieved against
/// nominal (the simulator's steps if it runs here, else the states the controller
/// answered), the nearest critical point and its link, method and activation, watchdog
/// holds per second, perception, dropped and lost messages, step time, simulated time.
pub fn status(name: &str, width: usize, prev: &ArmFigures, now: &ArmFigures, dt_s: f64) -> String {
    let mut out = format!("{name:<width$}");
    let sim = now.sim.map(|s| (s, prev.sim.unwrap_or_default()));
    let control = now.control.map(|c| (c, prev.control.unwrap_or_default()));
    match (sim, control) {
        (Some((s, p)), _) => {
            let _ = write!(out, "  {:>5.0}/{:.0} Hz", rate_hz(p.steps, s.steps, dt_s), s.nominal_hz);
        }
        (None, Some((c, p))) => {
            let _ = write!(out, "  {:>5.0}/{:.0} Hz", rate_hz(p.answered, c.answered, dt_s), c.nominal_hz);
        }
        (None, None) => out.push_str("  waiting"),
    }
    if let Some((c, _)) = control {
        distance(&mut out, c.min_distance_m, c.link, c.avoided);
        let symbol = activation_symbol(c.method);
        let _ = write!(out, "  {}", c.method);
        if !symbol.is_empty() {
            let _ = write!(out, " {symbol} {:.2}", c.activation);
        }
    }
    if let Some((s, p)) = sim {
        let _ = write!(out, "  holds {:.0}/s", rate_hz(p.holds, s.holds, dt_s));
        if s.held {
            out.push_str(" HELD");
        }
    }
    if let Some((c, _)) = control {
        out.push_str(if c.stale { "  perception STALE" } else { "  perception ok" });
        if c.aborted {
            out.push_str("  task ABORTED");
        }
        let _ = write!(out, "  drops {}", c.drops);
        if c.lost_states > 0 {
            let _ = write!(out, "  lost {}", c.lost_states);
        }
        let _ = write!(out, "  step {:.0} µs", c.compute_ns as f64 / 1e3);
    }
    if let Some((s, _)) = sim {
        let _ = write!(out, "  t {:.1} s", s.t_s);
    }
    out
}

/// What happened, for the end of the run: a line for the cell (simulated against wall time,
/// late periods) when the simulator ran here, then a line per arm (steps, holds, stale
/// commands; states answered, lost, dropped, the nearest distance and its link). Empty
/// when no service wrote anything.
pub fn summary(board: &Board) -> Vec<String> {
    summary_of(&board.snapshot(), board.elapsed(), board.late_periods())
}

fn summary_of(arms: &[(String, ArmFigures)], wall: Duration, late_periods: u64) -> Vec<String> {
    let mut lines = Vec::new();
    let wall_s = wall.as_secs_f64();
    let t_s = arms.iter().filter_map(|(_, a)| a.sim.map(|s| s.t_s)).fold(f64::NAN, f64::max);
    if t_s.is_finite() {
        lines.push(format!(
            "summary: {t_s:.2} s simulated in {wall_s:.2} s of wall time ({:.2}× real time), {late_periods} late periods",
            if wall_s > 0.0 { t_s / wall_s } else { 0.0 }
        ));
    } else if !arms.is_empty() {
        lines.push(format!("summary: {wall_s:.2} s of wall time"));
    }
    for (name, a) in arms {
        let mut l = format!("  {name}:");
        if let Some(s) = a.sim {
            let _ = write!(l, " {} steps, {} watchdog holds, {} stale commands;", s.steps, s.holds, s.stale_commands);
        }
        if let Some(c) = a.control {
            let _ = write!(
                l,
                " {} {} states answered, {} lost, {} bad messages dropped,",
                c.method, c.answered, c.lost_states, c.drops
            );
            if c.closest_m.is_finite() {
                let _ = write!(l, " closest {:.3} m", c.closest_m);
                if let Some(k) = c.closest_link {
                    let _ = write!(l, " (link {k})");
                }
            } else {
                l.push_str(" no critical point");
            }
            if c.aborted {
                l.push_str(", task aborted");
            }
        }
        lines.push(l.trim_end_matches([';', ',']).to_string());
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControlFigures, SimFigures};

    fn arm(steps: u64, holds: u64, answered: u64) -> ArmFigures {
        ArmFigures {
            sim: Some(SimFigures {
                steps,
                t_s: steps as f64 / 1e3,
                nominal_hz: 1e3,
                holds,
                held: false,
                stale_commands: 0,
            }),
            control: Some(ControlFigures {
                answered,
                nominal_hz: 1e3,
                method: "PT",
                min_distance_m: 0.1324,
                link: Some(5),
                avoided: "obstacle",
                activation: 0.42,
                closest_m: 0.081,
                closest_link: Some(4),
                ..ControlFigures::default()
            }),
        }
    }

    #[test]
    fn the_line_says_rate_method_distance_holds_and_perception() {
        let l = status("left", 6, &arm(1000, 2, 1000), &arm(1250, 5, 1250), 0.25);
        assert_eq!(
            l,
            "left     1000/1000 Hz  d 0.132 m (link 5, obstacle)  PT λ 0.42  holds 12/s  perception ok  drops 0  step 0 µs  t 1.2 s"
        );
        // A controller alone: its own rate, no simulator figures.
        let mut c = arm(0, 0, 500);
        c.sim = None;
        let mut p = c;
        p.control = Some(ControlFigures { answered: 400, ..c.control.unwrap_or_default() });
        let l = status("right", 5, &p, &c, 0.1);
        assert!(l.starts_with("right   1000/1000 Hz  d 0.132 m (link 5, obstacle)  PT λ 0.42"), "{l}");
        assert!(!l.contains("holds") && !l.contains(" t "), "{l}");
        // Nothing within d_i, CF (no activation), stale, aborted, lost states.
        let mut q = c;
        q.control = Some(ControlFigures {
            method: "CF",
            min_distance_m: f64::INFINITY,
            stale: true,
            aborted: true,
            lost_states: 3,
            ..c.control.unwrap_or_default()
        });
        assert_eq!(
            status("r", 1, &c, &q, 0.1),
            "r      0/1000 Hz  clear  CF  perception STALE  task ABORTED  drops 0  lost 3  step 0 µs"
        );
        assert_eq!(status("x", 1, &ArmFigures::default(), &ArmFigures::default(), 0.1), "x  waiting");
    }

    #[test]
    fn the_summary_counts_what_happened() {
        let s = summary_of(&[("left".into(), arm(2000, 3, 1990))], Duration::from_secs(4), 7);
        assert_eq!(
            s,
            [
                "summary: 2.00 s simulated in 4.00 s of wall time (0.50× real time), 7 late periods",
                "  left: 2000 steps, 3 watchdog holds, 0 stale commands; PT 1990 states answered, 0 lost, 0 bad messages dropped, closest 0.081 m (link 4)",
            ]
        );
        assert!(summary_of(&[], Duration::from_secs(1), 0).is_empty());
    }
}
