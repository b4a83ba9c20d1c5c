//! One master seed, many named streams. Every random choice in the project draws from a
//! stream derived from the master seed and a stable name, so adding a stream never shifts
//! another and seed 0 is a seed like any other.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random generator every stream uses.
pub type Stream = ChaCha8Rng;

/// Derives named random streams from one master seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seeds {
    master: u64,
}

impl Seeds {
    /// Seeds rooted at `master`.
    pub fn new(master: u64) -> Self {
        Self { master }
    }

    /// The master seed.
    pub fn master(&self) -> u64 {
        self.master
    }

    /// The stream called `name` (e.g. "scene", "explore", "replay").
    pub fn stream(&self, name: &str) -> Stream {
        Stream::from_seed(self.key(name))
    }

    /// A 64-bit seed for libraries that take one (e.g. `tch::manual_seed`).
    pub fn u64_for(&self, name: &str) -> u64 {
        let k = self.key(name);
        u64::from_le_bytes(k[..8].try_into().expect("8 bytes"))
    }

    /// Seeds derived for a sub-task, e.g. trial `i` of an evaluation.
    pub fn child(&self, name: &str, index: u64) -> Seeds {
        Seeds {
            master: splitmix(splitmix(self.master ^ fnv1a(name.as_bytes())) ^ index),
        }
    }

    fn key(&self, name: &str) -> [u8; 32] {
        let mut state = self.master ^ fnv1a(name.as_bytes()).rotate_left(17);
        let mut key = [0u8; 32];
        for chunk in key.chunks_mut(8) {
            state = splitmix(state);
            chunk.copy_from_slice(&state.to_le_bytes());
        }
        key
    }
}

/// FNV-1a, 64 bit: a stable hash of bytes (std's hasher may change between Rust versions).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn same_name_same_stream_different_names_differ() {
        let s = Seeds::new(0);
        assert_eq!(s.stream("scene").next_u64(), s.stream("scene").next_u64());
        assert_ne!(s.stream("scene").next_u64(), s.stream("explore").next_u64());
        assert_ne!(
            Seeds::new(1).stream("scene").next_u64(),
            s.stream("scene").next_u64()
        );
        assert_ne!(s.child("trial", 0), s.child("trial", 1));
    }
}
