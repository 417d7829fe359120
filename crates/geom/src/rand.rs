//! A seeded xorshift64 stream (Marsaglia 2003: shifts 13, 7, 17), so that sampled volumes,
//! point sets and randomised tests repeat exactly, bit for bit, on every machine. Not for
//! cryptography, and not a statistical workhorse: a few uniform numbers in a small loop.

/// The stream; `new(seed)` with a non-zero seed.
#[derive(Clone, Debug)]
pub struct Xorshift64(u64);

impl Xorshift64 {
    /// A stream from `seed` (zero, the generator's fixed point, is replaced by 1).
    pub fn new(seed: u64) -> Xorshift64 {
        Xorshift64(seed.max(1))
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1) from the top 24 bits (every value an exact f32).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [0, 1) from the top 53 bits (every value an exact f64).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published xorshift64 (13, 7, 17) from seed 1 starts 1082269761, …; values lie in
    /// [0, 1) and the same seed repeats the stream.
    #[test]
    fn the_stream_is_marsaglias_and_repeats() {
        let mut r = Xorshift64::new(1);
        assert_eq!(r.next_u64(), 1_082_269_761);
        let (mut a, mut b) = (Xorshift64::new(42), Xorshift64::new(42));
        for _ in 0..1000 {
            let (x, y) = (a.f32(), b.f64());
            assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
        }
        let (mut c, mut d) = (Xorshift64::new(7), Xorshift64::new(7));
        assert!((0..100).all(|_| c.next_u64() == d.next_u64()));
        assert_ne!(Xorshift64::new(7).next_u64(), Xorshift64::new(8).next_u64());
    }
}
