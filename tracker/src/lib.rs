//! The method of Luo & Wen (2023), free of any simulator: it takes sensor frames and poses and
//! returns estimates and commands, so the same code can run on the robot.
pub mod avoid;
pub mod calibration;
pub mod cluster;
pub mod detect;
pub mod extrinsic;
pub mod file;
pub mod follow;
pub mod fusion;
pub mod kalman;
pub mod poses;
pub mod roi;
pub mod sensors;
pub mod stamp;
pub mod static_map;
pub mod voxel;
pub mod yolo;
