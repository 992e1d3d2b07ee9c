//! Warnings that cannot flood a log at control rate.

use std::time::{Duration, Instant};

/// A warning logged at most once a second, with the count of those suppressed since.
#[derive(Debug, Default)]
pub struct Throttled {
    last: Option<Instant>,
    suppressed: u64,
}

impl Throttled {
    /// Nothing logged yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Log with `what(suppressed)` if a second passed since the last, else count it.
    pub fn warn(&mut self, what: impl FnOnce(u64)) {
        let now = Instant::now();
        if self.last.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1)) {
            what(self.suppressed);
            self.last = Some(now);
            self.suppressed = 0;
        } else {
            self.suppressed += 1;
        }
    }
}
