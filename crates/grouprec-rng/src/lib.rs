//! The host random streams — splitmix64 and xoshiro256** — written once, with no dependencies,
//! each pinned by a test to the words it has always produced.
//!
//! Three generators of the workspace are built from these steps: the Gumbel noise of the
//! relation head (`grouprec_model::GumbelRng`, one splitmix64 word of state), the data loader's
//! seeded shuffle (`grouprec_data::loader::SplitMix64`, this crate's [`SplitMix64`]) and the
//! trainer's serialisable stream (`grouprec_train::HostRng`, xoshiro256** seeded through
//! splitmix64). Checkpoints store their states and the README's demo numbers follow from their
//! outputs, so a change to any word here is a breaking change, caught by the pinned tests.
//!
//! The steps work on plain state (`u64`, `[u64; 4]`) so that each user keeps its own state
//! layout and serialisation. None of this is cryptographic.
//!
//! The splitmix64 *hash* that defines the fixtures' formula weights
//! (`grouprec_parity::formula`) is deliberately not routed through here: its definition is
//! the fixtures' README, not this stream.
#![warn(missing_docs)]

/// The golden-ratio increment of splitmix64 (the fractional part of φ in 64 bits).
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// One splitmix64 step (Steele, Lea & Flood 2014): advances `state` by the golden gamma and
/// returns the mixed word.
#[inline]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(GOLDEN_GAMMA);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A splitmix64 generator whose whole state is the one public word: `SplitMix64(seed)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        splitmix64(&mut self.0)
    }
}

/// The xoshiro256** state for `seed`: four consecutive splitmix64 words from `seed`, as the
/// xoshiro authors recommend (never all zero, since splitmix64 is a bijection of its counter).
pub fn xoshiro256_seed(seed: u64) -> [u64; 4] {
    let mut x = seed;
    [splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x)]
}

/// One xoshiro256** step (Blackman & Vigna 2018) on `s`, returning the scrambled word. An
/// all-zero state stays zero forever: callers reject it when restoring a saved state.
#[inline]
pub fn xoshiro256_next(s: &mut [u64; 4]) -> u64 {
    let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
    let t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(45);
    result
}

/// A uniform `f32` in `[0, 1)` from the top 24 bits of `bits` (every value exact, like
/// `torch.rand`'s float32 grid).
#[inline]
pub fn unit_f32(bits: u64) -> f32 {
    (bits >> 40) as f32 / (1u64 << 24) as f32
}

/// A uniform `f64` in `[0, 1)` from the top 53 bits of `bits`.
#[inline]
pub fn unit_f64(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    // Every pinned value below was printed by the generators as they stood before they moved
    // here (grouprec-data's loader, grouprec-model's GumbelRng, grouprec-train's HostRng).

    #[test]
    fn splitmix64_words_are_pinned() {
        // Seed 0 also gives the published reference words (0xE220A8397B1DCDAF first).
        let mut r = SplitMix64(0);
        let words: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(
            words,
            [
                0xE220_A839_7B1D_CDAF,
                0x6E78_9E6A_A1B9_65F4,
                0x06C4_5D18_8009_454F,
                0xF88B_B8A8_724C_81EC
            ]
        );
        let mut state = 42;
        let words: Vec<u64> = (0..4).map(|_| splitmix64(&mut state)).collect();
        assert_eq!(
            words,
            [
                0xBDD7_3226_2FEB_6E95,
                0x28EF_E333_B266_F103,
                0x4752_6757_130F_9F52,
                0x581C_E1FF_0E4A_E394
            ]
        );
        assert_eq!(state, 42u64.wrapping_add(4u64.wrapping_mul(GOLDEN_GAMMA)));
    }

    #[test]
    fn xoshiro256_seed_and_words_are_pinned() {
        let mut s = xoshiro256_seed(42);
        assert_eq!(
            s,
            [
                0xBDD7_3226_2FEB_6E95,
                0x28EF_E333_B266_F103,
                0x4752_6757_130F_9F52,
                0x581C_E1FF_0E4A_E394
            ]
        );
        let words: Vec<u64> = (0..4).map(|_| xoshiro256_next(&mut s)).collect();
        assert_eq!(
            words,
            [
                0x1578_0B2E_0C2E_C716,
                0x6104_D986_6D11_3A7E,
                0xAE17_5332_39E4_99A1,
                0xECB8_AD47_03B3_60A1
            ]
        );
        let mut s = xoshiro256_seed(0);
        assert_eq!(
            [xoshiro256_next(&mut s), xoshiro256_next(&mut s)],
            [0x99EC_5F36_CB75_F2B4, 0xBF6E_1F78_4956_452A]
        );
    }

    #[test]
    fn xoshiro256_matches_the_reference_implementation() {
        // xoshiro256** from the authors' C code with s = [1, 2, 3, 4].
        let mut s = [1, 2, 3, 4];
        let words: Vec<u64> = (0..4).map(|_| xoshiro256_next(&mut s)).collect();
        assert_eq!(words, [11520, 0, 1_509_978_240, 1_215_971_899_390_074_240]);
    }

    #[test]
    fn unit_floats_take_the_top_bits() {
        assert_eq!(unit_f32(0), 0.0);
        assert_eq!(unit_f32(u64::MAX), 1.0 - 1.0 / (1u64 << 24) as f32);
        assert_eq!(unit_f32(1 << 63), 0.5);
        assert_eq!(unit_f32((1 << 40) - 1), 0.0, "bits below the top 24 are ignored");
        assert_eq!(unit_f64(u64::MAX), 1.0 - 1.0 / (1u64 << 53) as f64);
        assert_eq!(unit_f64(1 << 63), 0.5);
        assert_eq!(unit_f64((1 << 11) - 1), 0.0);
    }
}
