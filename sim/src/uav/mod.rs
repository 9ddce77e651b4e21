//! The drone: its flight references and the controller that flies them.
pub mod controller;
pub mod pilot;
pub mod replay;
pub mod spline;
pub mod trajectory;

pub use controller::{FlightController, Gains};
pub use spline::Reference;
pub use trajectory::Trajectory;
