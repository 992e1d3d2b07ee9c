//! Message time. Stamps on the wire are nanoseconds of the cell's clock (`stamp_ns`,
//! `sent_ns`, `t_ns`); the code computes in seconds. The two conversions, written once.

/// Nanoseconds in a second.
pub const NS_PER_S: f64 = 1e9;

/// The stamp of `t_s` seconds: nanoseconds, rounded; a negative or NaN time is 0.
pub fn ns_of_s(t_s: f64) -> u64 {
    (t_s * NS_PER_S).round().max(0.0) as u64
}

/// The seconds of stamp `ns`.
pub fn s_of_ns(ns: u64) -> f64 {
    ns as f64 / NS_PER_S
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_and_stamps_round_trip_and_bad_times_are_zero() {
        assert_eq!(ns_of_s(0.0025), 2_500_000);
        assert_eq!(ns_of_s(1.0 / 3.0), 333_333_333);
        assert_eq!(s_of_ns(ns_of_s(12.5)), 12.5);
        assert_eq!(ns_of_s(-1.0), 0);
        assert_eq!(ns_of_s(f64::NAN), 0);
    }
}
