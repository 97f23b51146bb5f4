//! The host RNG every source of training randomness draws from (the loader's shuffle, synthetic
//! scenes, the seeds of the Gumbel noise): xoshiro256** seeded through splitmix64, the steps of
//! `grouprec-rng`. Its whole state is four `u64`s, serialisable, so a checkpoint can hold it
//! and a resumed run continues the same stream.

use grouprec_model::GumbelRng;
use serde::{Deserialize, Serialize};

/// A seeded, serialisable PRNG (xoshiro256**). Not cryptographic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HostRng {
    s: [u64; 4],
    /// The second Box–Muller value, kept so that draws pair up exactly across a save/restore.
    #[serde(default)]
    spare_normal: Option<u64>,
}

/// The complete state of a [`HostRng`].
///
/// Serialises its words as hexadecimal strings: exact in every format, including TOML, whose
/// integers stop at `i64::MAX`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "StateRepr", try_from = "StateRepr")]
pub struct HostRngState {
    /// The four xoshiro words.
    pub s: [u64; 4],
    /// A cached second normal sample (its `f64` bits), if any.
    pub spare_normal: Option<u64>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateRepr {
    s: [String; 4],
    spare_normal: Option<String>,
}

impl From<HostRngState> for StateRepr {
    fn from(v: HostRngState) -> Self {
        Self {
            s: v.s.map(|w| format!("{w:016x}")),
            spare_normal: v.spare_normal.map(|w| format!("{w:016x}")),
        }
    }
}

impl TryFrom<StateRepr> for HostRngState {
    type Error = String;
    fn try_from(r: StateRepr) -> Result<Self, String> {
        let word = |w: &str| u64::from_str_radix(w, 16).map_err(|e| format!("RNG word {w:?}: {e}"));
        let mut s = [0u64; 4];
        for (dst, w) in s.iter_mut().zip(&r.s) {
            *dst = word(w)?;
        }
        if s == [0; 4] {
            return Err("RNG state of all zeros (xoshiro would emit zeros forever)".into());
        }
        let spare_normal = r.spare_normal.as_deref().map(word).transpose()?;
        Ok(Self { s, spare_normal })
    }
}

impl HostRng {
    /// A generator seeded with `seed` (the four words come from splitmix64, never all zero).
    pub fn seeded(seed: u64) -> Self {
        Self { s: grouprec_rng::xoshiro256_seed(seed), spare_normal: None }
    }

    /// The state; [`HostRng::from_state`] continues the same stream.
    pub fn state(&self) -> HostRngState {
        HostRngState { s: self.s, spare_normal: self.spare_normal }
    }

    /// Restores a saved state.
    pub fn from_state(state: HostRngState) -> Self {
        let s = if state.s == [0; 4] { Self::seeded(0).s } else { state.s };
        Self { s, spare_normal: state.spare_normal }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        grouprec_rng::xoshiro256_next(&mut self.s)
    }

    /// Uniform in `[0, 1)` with 24 random bits.
    pub fn uniform_f32(&mut self) -> f32 {
        grouprec_rng::unit_f32(self.next_u64())
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform_f64(&mut self) -> f64 {
        grouprec_rng::unit_f64(self.next_u64())
    }

    /// Uniform in `[lo, hi)`.
    pub fn range_f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform_f64()
    }

    /// Uniform integer in `0..n` (Lemire's multiply-shift with rejection; `n > 0`).
    ///
    /// # Panics
    /// If `n == 0`.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(n);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }

    /// Uniform index in `lo..=hi`.
    pub fn range_usize(&mut self, lo: usize, hi: usize) -> usize {
        lo + self.below((hi - lo + 1) as u64) as usize
    }

    /// `true` with probability `p`.
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform_f64() < p
    }

    /// Standard normal (Box–Muller; the second value of each pair is cached in the state).
    pub fn normal(&mut self) -> f64 {
        if let Some(bits) = self.spare_normal.take() {
            return f64::from_bits(bits);
        }
        // u1 in (0, 1] so ln is finite.
        let u1 = 1.0 - self.uniform_f64();
        let u2 = self.uniform_f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let theta = std::f64::consts::TAU * u2;
        self.spare_normal = Some((r * theta.sin()).to_bits());
        r * theta.cos()
    }

    /// Normal with mean `mean` and standard deviation `std`.
    pub fn normal_with(&mut self, mean: f64, std: f64) -> f64 {
        mean + std * self.normal()
    }

    /// Fisher–Yates shuffle in place.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            items.swap(i, j);
        }
    }

    /// A random permutation of `0..n`.
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        self.shuffle(&mut p);
        p
    }

    /// One epoch's batches of sample indices: a shuffled permutation of `0..n` cut into
    /// batches of `batch_size`, the last one partial (a shuffling `DataLoader` with
    /// `drop_last = False`). `n.div_ceil(batch_size)` batches.
    pub fn epoch_batches(&mut self, n: usize, batch_size: usize) -> Vec<Vec<usize>> {
        self.permutation(n).chunks(batch_size.max(1)).map(<[usize]>::to_vec).collect()
    }

    /// A [`GumbelRng`] for one forward pass, seeded from this stream (so Gumbel noise is
    /// reproducible from the host state alone).
    pub fn gumbel_rng(&mut self) -> GumbelRng {
        GumbelRng::seeded(self.next_u64())
    }

    /// An independent child generator (for a sub-task that must not disturb this stream's
    /// order, e.g. a scene generator); advances this stream by one draw.
    pub fn fork(&mut self) -> Self {
        Self::seeded(self.next_u64())
    }
}

/// Dataset loaders shuffle with the run's RNG, so their order is saved in checkpoints too.
impl grouprec_data::loader::RandomSource for HostRng {
    fn next_u64(&mut self) -> u64 {
        HostRng::next_u64(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let mut a = HostRng::seeded(7);
        let mut b = HostRng::seeded(7);
        let mut c = HostRng::seeded(8);
        let xa: Vec<u64> = (0..100).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..100).map(|_| b.next_u64()).collect();
        let xc: Vec<u64> = (0..100).map(|_| c.next_u64()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn xoshiro_reference_vector() {
        // xoshiro256** from the reference implementation with s = [1, 2, 3, 4].
        let mut r = HostRng::from_state(HostRngState { s: [1, 2, 3, 4], spare_normal: None });
        assert_eq!(r.next_u64(), 11520);
        assert_eq!(r.next_u64(), 0);
        assert_eq!(r.next_u64(), 1509978240);
        assert_eq!(r.next_u64(), 1215971899390074240);
    }

    /// Checkpoints and the README's demo numbers follow from this stream: every value below was
    /// printed by `HostRng` before its steps moved to `grouprec-rng`, and must never change.
    #[test]
    fn seeded_stream_is_pinned() {
        let mut r = HostRng::seeded(42);
        assert_eq!(
            r.state().s,
            [
                0xBDD7_3226_2FEB_6E95,
                0x28EF_E333_B266_F103,
                0x4752_6757_130F_9F52,
                0x581C_E1FF_0E4A_E394
            ]
        );
        let words: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(
            words,
            [
                0x1578_0B2E_0C2E_C716,
                0x6104_D986_6D11_3A7E,
                0xAE17_5332_39E4_99A1,
                0xECB8_AD47_03B3_60A1
            ]
        );
        assert_eq!(r.uniform_f32().to_bits(), 0x3F7D_E6DC);
        assert_eq!(r.uniform_f64().to_bits(), 0x3FE8_A1B4_A620_2F2A);
        assert_eq!(r.normal().to_bits(), 0x3FED_FB98_9FA2_2575);
        assert_eq!(r.normal().to_bits(), 0xBFF4_A1AF_C5A1_3A38);
        assert_eq!(r.below(13), 9);
        assert_eq!(r.permutation(8), [0, 3, 2, 5, 6, 1, 7, 4]);
        assert_eq!(r.gumbel_rng().state(), 0x9DE4_159E_DA9C_EF95);
        assert_eq!(r.fork().next_u64(), 0x2834_FA9B_E64E_67CE);
    }

    #[test]
    fn save_restore_mid_stream_continues_identically() {
        let mut a = HostRng::seeded(42);
        for _ in 0..37 {
            a.next_u64();
        }
        let _ = a.normal(); // leaves a cached spare
        let saved = serde_json::to_string(&a.state()).expect("serialise");
        let mut b = HostRng::from_state(serde_json::from_str(&saved).expect("deserialise"));
        for _ in 0..50 {
            assert_eq!(a.normal().to_bits(), b.normal().to_bits());
            assert_eq!(a.uniform_f32().to_bits(), b.uniform_f32().to_bits());
            assert_eq!(a.below(13), b.below(13));
        }
        let whole: HostRng =
            serde_json::from_str(&serde_json::to_string(&a).expect("ser")).expect("de");
        assert_eq!(whole, a);
    }

    #[test]
    fn uniform_and_normal_moments() {
        let mut r = HostRng::seeded(1);
        let n = 200_000;
        let u: Vec<f64> = (0..n).map(|_| r.uniform_f64()).collect();
        assert!(u.iter().all(|&x| (0.0..1.0).contains(&x)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        let f: Vec<f32> = (0..1000).map(|_| r.uniform_f32()).collect();
        assert!(f.iter().all(|&x| (0.0..1.0).contains(&x)));
        let z: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let m = z.iter().sum::<f64>() / n as f64;
        let v = z.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.01 && (v - 1.0).abs() < 0.02, "{m} {v}");
    }

    #[test]
    fn shuffle_is_a_seeded_permutation() {
        let mut a = HostRng::seeded(3);
        let mut b = HostRng::seeded(3);
        let p = a.permutation(100);
        assert_eq!(p, b.permutation(100));
        let mut sorted = p.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..100).collect::<Vec<_>>());
        assert_ne!(p, (0..100).collect::<Vec<_>>());
        // every position reachable: first element over many shuffles covers 0..5
        let mut seen = [false; 5];
        for _ in 0..200 {
            seen[a.permutation(5)[0]] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn epoch_batches_cover_every_sample_once() {
        let mut r = HostRng::seeded(4);
        let b = r.epoch_batches(100, 32);
        assert_eq!(b.iter().map(Vec::len).collect::<Vec<_>>(), vec![32, 32, 32, 4]);
        let mut all: Vec<usize> = b.concat();
        all.sort_unstable();
        assert_eq!(all, (0..100).collect::<Vec<_>>());
        assert_ne!(r.epoch_batches(100, 32), b, "a new order each epoch");
        assert!(r.epoch_batches(0, 32).is_empty());
    }

    #[test]
    fn gumbel_rng_is_derived_from_the_host_stream() {
        let mut a = HostRng::seeded(9);
        let mut b = HostRng::seeded(9);
        assert_eq!(a.gumbel_rng().state(), b.gumbel_rng().state());
        assert_eq!(a.next_u64(), b.next_u64());
    }
}
