//! A ChaCha8 generator's exact position as checkpoint data (seed, stream, word
//! position), so a resumed environment draws the same numbers it would have drawn.

use bodyhand_policy::env::StateError;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    seed: Vec<u8>,
    stream: u64,
    /// u128 as text (JSON numbers stop at 64 bits).
    word_pos: String,
}

impl RngState {
    pub fn of(rng: &ChaCha8Rng) -> RngState {
        RngState { seed: rng.get_seed().to_vec(), stream: rng.get_stream(), word_pos: rng.get_word_pos().to_string() }
    }

    pub fn to_rng(&self) -> Result<ChaCha8Rng, StateError> {
        use rand::SeedableRng;
        let seed: [u8; 32] = self.seed.as_slice().try_into().map_err(|_| StateError::Mismatch("bad RNG seed in the checkpoint".into()))?;
        let mut r = ChaCha8Rng::from_seed(seed);
        r.set_stream(self.stream);
        r.set_word_pos(self.word_pos.parse().map_err(|_| StateError::Mismatch("bad RNG position in the checkpoint".into()))?);
        Ok(r)
    }
}
