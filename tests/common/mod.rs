//! Helpers shared by the integration tests.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;

use sim::run::{RunOutput, run};
use sim::scenario::Scenario;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `tandem` program run from the repository root, as a user runs it.
pub fn tandem(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_tandem")).args(args).current_dir(repo()).output().expect("tandem runs")
}

pub fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    let file = repo().join("scenes").join(name);
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&file, &sets).unwrap_or_else(|e| panic!("{e}"))
}

pub fn fly(name: &str, overrides: &[&str]) -> RunOutput {
    run(&scenario(name, overrides)).unwrap_or_else(|e| panic!("{e}"))
}

/// The authors' logged indoor flight, read from ../shared at run time (never copied here).
pub fn authors_flight() -> PathBuf {
    let p = repo().join("../shared/reference/gta-indoor/uav_gt.txt");
    assert!(p.is_file(), "the reference flight {} is missing: the project expects ../shared beside the checkout", p.display());
    p
}
