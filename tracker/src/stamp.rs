//! Times as the robot's drivers write them: ROS 2 stamps are integer nanoseconds. The tracker is
//! given every time on that grid, live or from a recorded bag, so a run written to MCAP and
//! tracked again from the file gives the same numbers bit for bit.

/// Nanoseconds since the time origin, the nearest to `s` seconds.
pub fn to_ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

/// Seconds for a stamp in nanoseconds (exact below 2^53 ns, 104 days).
pub fn to_s(ns: i64) -> f64 {
    ns as f64 / 1e9
}

/// `s` moved onto the nanosecond grid: what reading it back from a stamp gives.
pub fn on_grid(s: f64) -> f64 {
    to_s(to_ns(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_time_on_the_grid_survives_a_stamp() {
        for s in [0.0, 0.002 * 37.0, 1.0 / 3.0, 599.998, -0.0123456789] {
            let g = on_grid(s);
            assert!((g - s).abs() <= 0.5e-9 + 1e-15, "{s} moved to {g}");
            assert_eq!(on_grid(g).to_bits(), g.to_bits());
            assert_eq!(to_s(to_ns(g)).to_bits(), g.to_bits());
        }
    }
}
