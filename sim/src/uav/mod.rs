//! The drone: its flight references and the controller that flies them.
pub mod controller;
pub mod pilot;
pub mod replay;
pub mod trajectory;

pub use controller::{FlightController, Gains};
pub use trajectory::{Reference, Trajectory};
