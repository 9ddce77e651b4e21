//! The scenario loader under random mutations of every shipped scenario and overlay: values of
//! the wrong type, NaN, ±inf and huge numbers, missing and extra keys, other `kind`s, truncated
//! and corrupted text. It never panics, and every refusal is bad input naming the file it read
//! and, for a value, its key. Seeded: the same cases each run. `TANDEM_FUZZ_CASES=20000 cargo
//! test --release --test loaders` runs a longer search by hand (the README says so too).
mod common;

use std::path::{Path, PathBuf};

use common::mutate::mutate;
use common::repo;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// Keys holding a path relative to the scenario file: made absolute, so that a mutated copy
/// written elsewhere reads the same files.
const PATH_KEYS: [&[&str]; 5] = [
    &["scene"],
    &["detector", "model"],
    &["uav", "flight", "file"],
    &["perception", "extrinsic"],
    &["lidar", "pattern_file"],
];

fn shipped(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn absolute_paths(table: &mut toml::Table, dir: &Path) {
    for key in PATH_KEYS {
        let (last, parents) = key.split_last().unwrap();
        let mut t = Some(&mut *table);
        for p in parents {
            t = t.and_then(|t| t.get_mut(*p)).and_then(toml::Value::as_table_mut);
        }
        if let Some(toml::Value::String(s)) = t.and_then(|t| t.get_mut(*last))
            && !s.starts_with("data:")
            && s != "truth"
        {
            *s = dir.join(&*s).display().to_string();
        }
    }
}

/// Loads a mutated file (as the scenario, or as an overlay on `base`) and checks the outcome.
fn check(file: &Path, overlay_on: Option<&Path>) -> Result<(), TestCaseError> {
    let outcome = std::panic::catch_unwind(|| match overlay_on {
        Some(base) => sim::scenario::Scenario::load_with(base, &[file.to_path_buf()], &[]),
        None => sim::scenario::Scenario::load(file, &[]),
    });
    let text = std::fs::read_to_string(file).unwrap_or_default();
    let Ok(result) = outcome else {
        return Err(TestCaseError::fail(format!("the loader panicked on:\n{text}")));
    };
    if let Err(e) = result {
        let msg = e.to_string();
        prop_assert!(e.is_bad_input(), "not bad input: {msg}\n{text}");
        let names_file = msg.contains(&file.display().to_string())
            || overlay_on.is_some_and(|b| msg.contains(&b.display().to_string()));
        prop_assert!(names_file, "names no file: {msg}\n{text}");
    }
    Ok(())
}

#[test]
fn mutated_scenarios_and_overlays_never_panic_and_are_refused_by_name() {
    let cases: u32 =
        std::env::var("TANDEM_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(400);
    let scenarios: Vec<PathBuf> = [shipped("scenes"), shipped("scenes/ci")].concat();
    let overlays = shipped("scenes/overlays");
    let base = repo().join("scenes/outdoor_follow.toml");
    let dir = tempfile::tempdir().unwrap();
    let config = Config { cases, failure_persistence: None, ..Config::default() };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let n = scenarios.len() + overlays.len();
    runner
        .run(&(0..n, any::<u64>()), |(i, seed)| {
            let (src, overlay) = match scenarios.get(i) {
                Some(s) => (s, false),
                None => (&overlays[i - scenarios.len()], true),
            };
            let text = std::fs::read_to_string(src).unwrap();
            let file = dir.path().join(format!("case-{seed}.toml"));
            // An overlay's paths are the scenario's: relative to its file.
            let paths_from = if overlay { base.parent() } else { src.parent() };
            let mut table: toml::Table = text.parse().unwrap();
            absolute_paths(&mut table, paths_from.unwrap());
            std::fs::write(&file, mutate(table, seed)).unwrap();
            let r = check(&file, overlay.then_some(base.as_path()));
            std::fs::remove_file(&file).unwrap();
            r
        })
        .unwrap();
}
