//! A sensor's own clock: the stamps it writes on its data are the true time plus a fixed offset
//! and a jitter (1σ, drawn per stamp). The tracker sees only these stamps; the score uses the
//! true times. Defaults, per sensor, in docs/SENSORS.md.
use crate::hash::gaussian;

/// `[camera.clock]`, `[lidar.clock]`.
#[derive(
    Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields, default)]
pub struct ClockSpec {
    /// Added to every stamp, s (default 0).
    pub offset_s: f64,
    /// 1σ of each stamp's error, s (default 0).
    pub jitter_s: f64,
}

impl ClockSpec {
    /// The first value out of range, as (key within the sensor's table, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        if !(self.offset_s.is_finite() && self.offset_s.abs() <= 1.0) {
            return Err((
                "clock.offset_s",
                format!("expected at most 1 s either way, found {}", self.offset_s),
            ));
        }
        if !(self.jitter_s.is_finite() && (0.0..=0.1).contains(&self.jitter_s)) {
            return Err((
                "clock.jitter_s",
                format!("expected 0 to 0.1 s, found {}", self.jitter_s),
            ));
        }
        Ok(())
    }

    /// The stamp written at true time `t` on the sensor's `index`-th message, in whole
    /// nanoseconds as a ROS 2 driver writes it.
    pub fn stamp(&self, t: f64, seed: u64, index: u64) -> f64 {
        tracker::stamp::on_grid(
            t + self.offset_s
                + if self.jitter_s > 0.0 { self.jitter_s * gaussian(seed, index) } else { 0.0 },
        )
    }
}
