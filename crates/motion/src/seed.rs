//! Seeds derived from seeds. Every seeded process that needs a seed per item (a corpus
//! clip, a benchmark replica) mixes its parts through SplitMix64's finalizer, so nearby
//! inputs give unrelated seeds and the same inputs always give the same seed.

/// SplitMix64 (Steele, Lea and Flood 2014): one step of the generator's output function.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    #[test]
    fn matches_the_reference_outputs() {
        // The first outputs of SplitMix64 seeded with 0 (state += golden gamma each call).
        let gamma = 0x9E37_79B9_7F4A_7C15u64;
        assert_eq!(super::splitmix64(0), 0xE220_A839_7B1D_CDAF);
        assert_eq!(super::splitmix64(gamma), 0x6E78_9E6A_A1B9_65F4);
    }
}
