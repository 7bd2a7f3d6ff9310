//! The counter-based RNG shared by dropout and the random depool. The WGSL copies in
//! `shaders/dropout.wgsl` and `shaders/depool.wgsl` compute the same bits: the mask of element `i`
//! depends only on `i` and the seed, so any step can be replayed exactly.

/// A 64-bit seed as the two words the shaders take.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug, Default)]
pub struct Seed(pub u64);

impl Seed {
    pub fn lo(self) -> u32 {
        self.0 as u32
    }

    pub fn hi(self) -> u32 {
        (self.0 >> 32) as u32
    }

    /// An independent seed for sub-stream `index` (a layer, a step), by SplitMix64.
    pub fn derive(self, index: u64) -> Seed {
        let mut z = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(index.wrapping_add(1)));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Seed(z ^ (z >> 31))
    }
}

/// PCG's RXS-M-XS output permutation of one 32-bit word.
fn permute(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// 32 random bits for `counter` under `seed`.
pub fn hash(counter: u32, seed: Seed) -> u32 {
    permute(permute(counter ^ seed.lo()).wrapping_add(seed.hi()))
}

/// A uniform float in [0, 1) from the top 24 bits, exact in f32.
pub fn uniform(counter: u32, seed: Seed) -> f32 {
    (hash(counter, seed) >> 8) as f32 * (1.0 / 16_777_216.0)
}
