//! Message rates per topic, in messages per second of simulated time.

/// Counts messages per second of simulated time.
#[derive(Debug, Default)]
pub(super) struct RateMeter {
    window_start_ns: Option<u64>,
    count: u64,
}

impl RateMeter {
    /// A message stamped `stamp_ns`; the rate when a full second closed.
    pub(super) fn tick(&mut self, stamp_ns: u64) -> Option<f64> {
        let start = *self.window_start_ns.get_or_insert(stamp_ns);
        if stamp_ns < start {
            // Time went back (a restarted simulator): start over.
            self.window_start_ns = Some(stamp_ns);
            self.count = 1;
            return None;
        }
        self.count += 1;
        let span_ns = stamp_ns - start;
        if span_ns >= 1_000_000_000 {
            let hz = (self.count - 1) as f64 / (span_ns as f64 / 1e9);
            self.window_start_ns = Some(stamp_ns);
            self.count = 1;
            Some(hz)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_count_messages_per_second_of_stamp_time() {
        let mut m = RateMeter::default();
        let mut got = None;
        for k in 0..=100u64 {
            got = m.tick(k * 10_000_000).or(got);
        }
        assert_eq!(got, Some(100.0), "101 messages 10 ms apart: 100 Hz");
        assert_eq!(m.tick(5), None, "time going back restarts the window");
    }
}
