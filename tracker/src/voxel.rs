//! Integer grid cells of 3D points, hashed fast: the static map and the clustering look a cell up
//! for every return of every frame.
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A cell key's hash: a multiply–rotate over its integers. The standard SipHash (made against
/// hostile keys) was most of the tracker's time; grid cells are not hostile.
#[derive(Default)]
pub struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(*b as u64);
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u64(i as u32 as u64);
    }
    fn write_i64(&mut self, i: i64) {
        self.write_u64(i as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(21) ^ i).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

pub type VoxelMap<K, V> = HashMap<K, V, BuildHasherDefault<VoxelHasher>>;

/// ⌊x⌋ as an integer, saturating as `x.floor() as i32` does, without the libm call that `floor`
/// is on a baseline x86-64, and without a branch: a room's coordinates change sign from return
/// to return, and a branch on it is mispredicted half the time.
pub fn floor_i32(x: f64) -> i32 {
    let t = x as i32;
    t.saturating_sub(((t as f64) > x) as i32)
}

/// As `floor_i32`, for `x.floor() as i64`.
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(((t as f64) > x) as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_floor_is_floor() {
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999999,
            -2.000001,
            1e12,
            -1e12,
            1e30,
            -1e30,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -2147483648.5,
            2147483647.5,
            -9.3e18,
            9.3e18,
        ] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }
}
