//! What the real-time simulator measures of its loop: per arm, the time from a state
//! published to the command answering it received (stamped in the subscription's callback),
//! kept in a histogram of fixed size (1 % wide bins from 1 µs to 10 s: nothing allocated per
//! step), and the run's summary written as `realtime.json` with `--out`.

use std::time::Duration;

use serde::Serialize;

/// Relative width of a bin.
const GROWTH: f64 = 1.01;
/// The first bin's upper edge (µs); shorter times count there.
const FIRST_US: f64 = 1.0;
/// Bins up to 10 s; longer times count in the last.
const BINS: usize = 1621;

/// A latency histogram with bins 1 % wide.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    n: u64,
    max_us: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { counts: vec![0; BINS], n: 0, max_us: 0.0 }
    }
}

impl LatencyHistogram {
    /// Count one time.
    pub fn record(&mut self, d: Duration) {
        let us = d.as_secs_f64() * 1e6;
        let bin = if us <= FIRST_US { 0 } else { ((us / FIRST_US).ln() / GROWTH.ln()).ceil() as usize };
        self.counts[bin.min(BINS - 1)] += 1;
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Times counted.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether nothing was counted.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The `q` quantile (µs), as the upper edge of its bin (at most 1 % above the time), the
    /// largest time for `q` = 1; `None` when empty.
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        if q >= 1.0 {
            return Some(self.max_us);
        }
        let rank = ((self.n - 1) as f64 * q.max(0.0)).round() as u64;
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Some((FIRST_US * GROWTH.powi(i as i32)).min(self.max_us));
            }
        }
        Some(self.max_us)
    }
}

/// One arm's loop in `realtime.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ArmLoop {
    /// The arm.
    pub arm: String,
    /// Periods answered by a fresh command since the arm's first, and periods since.
    pub answered: [u64; 2],
    /// Commands timed: the newest of each period, answering one of the arm's last 8 states.
    pub timed: u64,
    /// State published → command received, p50 / p99 / max (µs).
    pub loop_p50_us: Option<f64>,
    /// See `loop_p50_us`.
    pub loop_p99_us: Option<f64>,
    /// See `loop_p50_us`.
    pub loop_max_us: Option<f64>,
}

/// A real-time run's summary (`realtime.json`).
#[derive(Debug, Clone, Serialize)]
pub struct RealtimeReport {
    /// Steps stepped.
    pub steps: u64,
    /// Wall-clock time of the run (s).
    pub wall_s: f64,
    /// Wake-ups more than a period late.
    pub late_periods: u64,
    /// Watchdog holds (all arms).
    pub watchdog_holds: u64,
    /// CPU time of this process over the run (s: user + system, every thread).
    pub cpu_s: Option<f64>,
    /// Each arm's loop.
    pub arms: Vec<ArmLoop>,
}

/// CPU time this process used so far (s: user + system, every thread), from
/// `/proc/self/stat` (10-ms ticks); `None` when it cannot be read.
pub fn cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/stat").ok()?;
    let f: Vec<&str> = text.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_a_bin_of_the_sorted_times() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.5), None);
        // 1..=1000 µs, and one of 20 s (beyond the last bin).
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        h.record(Duration::from_secs(20));
        assert_eq!(h.len(), 1001);
        for (q, want) in [(0.5, 501.0), (0.99, 991.0), (0.0, 1.0)] {
            let got = h.quantile_us(q).unwrap();
            assert!(got >= want - 1e-9 && got <= want * GROWTH + 1e-9, "q {q}: {got} for {want}");
        }
        assert_eq!(h.quantile_us(1.0), Some(20e6));
        let mut z = LatencyHistogram::default();
        z.record(Duration::ZERO);
        assert_eq!(z.quantile_us(0.5), Some(0.0), "capped at the largest time");
    }
}
