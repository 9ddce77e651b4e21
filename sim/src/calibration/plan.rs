//! The scenario's `[calibration]` table: the board poses of a calibration run, apart from the
//! run itself so that reading a scenario does not reach the simulation.
use serde::Deserialize;

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Initial {
    /// Start the solver from a CAD-like guess: the true extrinsic off by the `guess_*` errors.
    #[default]
    Guess,
    /// No guess: the closed-form DLT start.
    ClosedForm,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoardPose {
    /// The board's centre in the LiDAR (sensor head) frame: x forward, y left, z up; metres.
    pub at: [f64; 3],
    /// Roll, pitch, yaw (degrees) of the board from facing the sensor squarely, upright.
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Width and height of the board's panel, metres (must match the scene's board).
    pub board_size_m: [f64; 2],
    /// Time after each move before the board counts as still.
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    /// Time the board is held still at each pose (LiDAR accumulation), seconds.
    pub hold_s: f64,
    #[serde(default)]
    pub initial: Initial,
    #[serde(default)]
    pub guess_rotation_error_deg: [f64; 3],
    #[serde(default)]
    pub guess_translation_error_m: [f64; 3],
    /// The smallest bright blob, in pixels, taken for the board in the image.
    #[serde(default = "default_min_pixels")]
    pub min_board_pixels: usize,
    pub poses: Vec<BoardPose>,
}

fn default_settle() -> f64 {
    0.1
}

fn default_min_pixels() -> usize {
    400
}

impl CalibrationConfig {
    /// How long the whole board schedule takes, seconds.
    pub fn schedule_s(&self) -> f64 {
        self.poses.len() as f64 * (self.settle_s + self.hold_s)
    }
}
