//! tandem's world: the MuJoCo scene with the F330 and the Scout-mini, the drone's flight
//! controller and references, the UGV's drive, scenarios and scores.
pub mod calibration;
pub mod camera;
pub mod dataset;
pub mod detector;
pub mod error;
pub mod lidar;
pub mod oracle;
pub mod perception;
pub mod pose;
pub mod record;
pub mod rig;
pub mod run;
pub mod scenario;
pub mod score;
pub mod uav;
pub mod ugv;
pub mod world;

pub use error::{Error, Result};
