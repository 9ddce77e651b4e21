//! Sensors falling silent for a while: a cable pulled, a driver restarting (`[[dropout]]`).
use serde::Deserialize;

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Sensor {
    Lidar,
    Camera,
}

/// A sensor publishing nothing in [from_s, to_s): a cable pulled, a driver restarting.
#[derive(Debug, Clone, Copy, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    pub sensor: Sensor,
    pub from_s: f64,
    pub to_s: f64,
}

impl Dropout {
    /// Whether this dropout silences `sensor` at time t.
    pub fn covers(&self, sensor: Sensor, t: f64) -> bool {
        self.sensor == sensor && self.from_s <= t && t < self.to_s
    }
}
