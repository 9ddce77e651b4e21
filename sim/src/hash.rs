//! Counter-based random numbers: a value drawn from where it is used (a pixel, a shot's index),
//! not from a stream, so it is the same whatever else is computed and in whatever order: a stereo
//! window's pixels equal the whole frame's, and a LiDAR shot's detection draw leaves the noise
//! stream alone.

/// splitmix64's finaliser of `x`.
pub fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// A hash as a uniform number in [0, 1).
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A standard normal number from two hashes of (`seed`, `index`) (Box–Muller).
pub fn gaussian(seed: u64, index: u64) -> f64 {
    let h = mix(seed ^ mix(index));
    (-2.0 * (1.0 - unit(h)).ln()).sqrt() * (std::f64::consts::TAU * unit(mix(h))).cos()
}
