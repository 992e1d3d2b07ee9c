//! A small deterministic generator, SplitMix64 (Steele, Lea and Flood, 2014): the same seed
//! gives the same stream on every machine, so rendered noise makes scenario runs with a
//! simulated camera reproducible bit for bit, and the suite's drawn cases and the fuzzer's
//! mutations are the same for a seed everywhere (the project's one copy of it; this is the
//! lowest floor the three share). Near-normal deviates as the sum of four uniforms
//! (Irwin–Hall), cheap enough for a deviate per pixel.

/// SplitMix64.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The golden-ratio increment of the state.
    const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

    /// The stream of seed `seed` (the renderer's seeding).
    pub fn new(seed: u64) -> Self {
        Self(seed ^ Self::GAMMA)
    }

    /// The stream whose state is `state` (a caller's own seeding).
    pub fn from_state(state: u64) -> Self {
        Self(state)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::GAMMA);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi), from the draw's top 53 bits.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..n (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next_u64() % n as u64) as usize }
    }

    /// Zero mean, unit variance, nearly normal (bounded at ±2√3): four 16-bit uniforms from
    /// one draw, summed.
    pub fn normal(&mut self) -> f64 {
        let x = self.next_u64();
        let s = (x & 0xFFFF) + ((x >> 16) & 0xFFFF) + ((x >> 32) & 0xFFFF) + (x >> 48);
        (s as f64 / 65536.0 - 2.0) * 3.0f64.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_has_zero_mean_and_unit_variance() {
        let mut r = SplitMix64::new(7);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
    }

    #[test]
    fn the_stream_is_splitmix64s() {
        // SplitMix64's outputs for state 1234567, as Vigna's splitmix64.c gives them (and an
        // independent implementation, in Python, agreed).
        let mut r = SplitMix64::from_state(1_234_567);
        let want = [6_457_827_717_110_365_317, 3_203_168_211_198_807_973, 9_817_491_932_198_370_423];
        for w in want {
            assert_eq!(r.next_u64(), w);
        }
        let mut u = SplitMix64::from_state(9);
        assert!((0..1000).map(|_| u.uniform(-2.0, 3.0)).all(|x| (-2.0..3.0).contains(&x)));
        assert!((0..1000).map(|_| u.below(7)).all(|k| k < 7));
        assert_eq!(u.below(0), 0);
    }

    #[test]
    fn same_seed_same_stream() {
        let (mut a, mut b) = (SplitMix64::new(3), SplitMix64::new(3));
        for _ in 0..10 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }
}
