//! The random numbers of the simulator's sensor noise and of the soak's
//! drive, faults and filler traffic: one xorshift64* generator, with no
//! dependency, so that the same seed gives the same drive byte for byte.

/// A deterministic xorshift64* generator.
#[derive(Debug, Clone)]
pub struct Rng(u64);

/// 2^64 / the golden ratio, odd.
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

impl Rng {
    /// Stream `stream` of `seed`, seeded through splitmix64: the soak's
    /// drive, faults and traffic each draw from their own stream of one seed.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut z = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        z = z.wrapping_add(GOLDEN_GAMMA);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Self((z ^ (z >> 31)) | 1)
    }

    /// Seeded with `seed` times the golden gamma: the sensor noise of a
    /// scenario's `[noise] seed` (the shipped drives' logs depend on it).
    pub fn from_seed(seed: u64) -> Self {
        Self(seed.wrapping_mul(GOLDEN_GAMMA) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `(0, 1)`: never 0, so its logarithm is finite.
    fn open_unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in `lo..hi` (integers; `hi > lo`).
    pub fn range_i64(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next_u64() % (hi - lo).max(1) as u64) as i64
    }

    /// Uniform in `0..n` (0 for `n = 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// +1 or -1, even odds.
    pub fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 { 1.0 } else { -1.0 }
    }

    /// A standard normal sample (Box-Muller on two draws in `(0, 1)`).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = self.open_unit();
        let u2 = self.open_unit();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    /// The first draws of both seedings, pinned (computed apart from this
    /// code): the shipped drives and the soak's schedules are made of them.
    #[test]
    fn sequences_are_pinned() {
        let mut noise = Rng::from_seed(42);
        let drawn: Vec<u64> = (0..3).map(|_| noise.next_u64()).collect();
        assert_eq!(
            drawn,
            [
                0x7c3d_3da7_30e9_fd2b,
                0xbc66_74d0_9f2b_33fc,
                0xc1cd_cc7e_2428_8d6f
            ]
        );
        let mut soak = Rng::new(1, 2);
        let drawn: Vec<u64> = (0..3).map(|_| soak.next_u64()).collect();
        assert_eq!(
            drawn,
            [
                0xecb8_e562_0137_f1cc,
                0xfd2b_4564_45fb_3f64,
                0x1590_2566_f65c_77a3
            ]
        );
    }

    #[test]
    fn draws_stay_in_their_ranges() {
        let mut rng = Rng::new(7, 0);
        for _ in 0..10_000 {
            let u = rng.unit();
            assert!((0.0..1.0).contains(&u));
            assert!((5..9).contains(&rng.range_i64(5, 9)));
            assert!(rng.below(3) < 3);
            assert!(rng.gaussian().is_finite());
        }
    }
}
