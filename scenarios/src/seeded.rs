//! Seeded random streams: every random source of a scenario (campaign draws, injected faults,
//! the false-positive sweep's textures) draws from one of these, seeded from the scenario, so
//! the same scenario gives the same numbers on every machine and thread.

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, seedable from any integer, the same numbers on
/// every platform.
#[derive(Clone, Debug)]
pub struct Stream(u64);

impl Stream {
    /// The stream of run `run` of a scenario seeded `seed`.
    pub fn for_run(seed: u64, run: u64) -> Self {
        let mut s = Self(seed ^ 0x6a09_e667_f3bc_c909);
        let a = s.next_u64();
        Self(a ^ run.wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi].
    pub fn uniform(&mut self, [lo, hi]: [f64; 2]) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Uniform below `n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_stream_depends_on_seed_and_index_only() {
        let a: Vec<u64> = (0..4).map(|_| Stream::for_run(1, 7).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Stream::for_run(1, 7).next_u64(),
            Stream::for_run(1, 8).next_u64()
        );
        assert_ne!(
            Stream::for_run(1, 7).next_u64(),
            Stream::for_run(2, 7).next_u64()
        );
    }

    #[test]
    fn uniform_and_normal_draws_have_their_moments() {
        let mut s = Stream::for_run(3, 0);
        let n = 20_000;
        let u: Vec<f64> = (0..n).map(|_| s.uniform([2.0, 4.0])).collect();
        assert!(u.iter().all(|v| (2.0..=4.0).contains(v)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 3.0).abs() < 0.02, "{mean}");
        let g: Vec<f64> = (0..n).map(|_| s.normal()).collect();
        let m = g.iter().sum::<f64>() / n as f64;
        let var = g.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.03 && (var - 1.0).abs() < 0.04, "{m} {var}");
    }
}
