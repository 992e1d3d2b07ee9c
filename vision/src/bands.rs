//! A frame's pixel pass in two bands of rows on two threads, where the machine has two
//! cores ([`crate::color`]'s class pass, [`crate::depth`]'s pixel loop): the default count
//! of bands, and the two bands run at once.

/// Bands of rows a frame is scanned in by default: 2 where the machine has two cores or
/// more, else 1.
pub(crate) fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(2))
}

/// `second` on a scoped thread of its own while `first` runs on this one; both results.
/// A panic of `second` is re-raised here (the passes cannot fail otherwise).
pub(crate) fn both<A, B: Send>(first: impl FnOnce() -> A, second: impl FnOnce() -> B + Send) -> (A, B) {
    std::thread::scope(|threads| {
        let other = threads.spawn(second);
        let mine = first();
        (mine, other.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design
    use super::*;

    #[test]
    fn both_bands_run_and_give_their_results_and_a_panic_is_the_callers() {
        let data: Vec<u32> = (0..100).collect();
        let (a, b) = both(|| data[..50].iter().sum::<u32>(), || data[50..].iter().sum::<u32>());
        assert_eq!((a, b), (1225, 3725));
        let caught = std::panic::catch_unwind(|| both(|| 1, || -> u32 { panic!("second band") }));
        assert!(caught.is_err());
        assert!((1..=2).contains(&default_threads()));
    }
}
