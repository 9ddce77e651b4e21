//! Every shell command the README and docs/*.md show runs as written: each ```sh block is run by
//! bash, in order, from a folder laid out as the checkout's root (its files linked in, its
//! folders made there with their entries linked, `runs/` its own), so that what one block writes
//! the next reads. `./target/release/tandem` there is a wrapper that shortens what would take
//! long (two simulated seconds, one flight, one trial, a few images; `--set duration_s=2` after
//! the command's own keys) and passes everything else through, so a documented key that no
//! longer exists is refused as it would be for a reader. A run that misses its `[expect]` only
//! because it was shortened counts as run. The commands that need a long run, a display, the
//! network or a cluster are skipped by name, each with its reason, and listed.
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::repo;

/// Commands not run, by what they contain, and why.
const SKIPPED: &[(&str, &str)] = &[
    ("make demo", "the main job: a full build and a 30 s run"),
    ("make test", "the suite this test is part of"),
    ("make scenarios", "every shipped scenario at full length: minutes"),
    ("make bench", "every benchmark at full length"),
    ("scripts/performance.sh", "every figure of docs/PERFORMANCE.md: half an hour"),
    ("scripts/realgap_sweep.py", "full replays of the authors' path, two minutes each"),
    ("pip install", "an install from the network"),
    ("python3 -m venv", "an environment installed from the network"),
    ("runs/train/bin/python", "training the detector: 25 minutes on two cores"),
    ("--spawn", "spawns Rerun's viewer, which needs a display"),
    (".venv-ray/bin/ray ", "starts or stops a Ray cluster"),
    ("--executor ray", "needs a Ray cluster"),
    ("robot.mcap", "the reader's own recording"),
    ("ros2 ", "ROS 2"),
    ("mcap info", "the mcap command-line tool"),
    ("cargo bench", "criterion's full measurement"),
];

/// The wrapper that stands for `./target/release/tandem`: the real program, shortened.
const WRAPPER: &str = r#"#!/usr/bin/env bash
real=REAL
sub=$1; shift
args=()
while (($#)); do
  case $1 in
    --n) args+=("$1" 5); shift 2 ;;
    --trials|--flights|--startup|--batch|--repeats) args+=("$1" 1); shift 2 ;;
    --seeds|--holdout-seeds) args+=("$1" "${2%%,*}"); shift 2 ;;
    --seconds|--duration-s) args+=("$1" 2); shift 2 ;;
    --rays) args+=("$1" 20000); shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
case $sub in
  run|score|snapshot|budget|tune|stress|realgap) args+=(--set duration_s=2) ;;
  dataset) [[ " ${args[*]} " == *" --n "* ]] || args+=(--n 5) ;;
esac
# Two seconds hold no row of the log after lock: compare from its first.
[ "$sub" = realgap ] && [[ " ${args[*]} " != *" --from-row "* ]] && args+=(--from-row 0)
[ "$sub" = stress ] && [[ " ${args[*]} " != *" --flights "* ]] && args+=(--flights 1 --duration-s 2)
err=$(mktemp)
"$real" "$sub" "${args[@]}" 2> >(tee "$err" >&2)
rc=$?
wait
# Shortened, a run can miss the thresholds its full length meets.
if [ $rc = 1 ] && grep -q "expectations not met" "$err"; then rc=0; fi
rm -f "$err"
exit $rc
"#;

/// The ```sh blocks of a Markdown file, each with the line it starts on.
fn sh_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        match (&mut current, line.trim_start()) {
            (None, l) if l.starts_with("```sh") => current = Some((i + 1, String::new())),
            (Some(_), l) if l.starts_with("```") => blocks.push(current.take().expect("open")),
            (Some((_, b)), _) => {
                b.push_str(line);
                b.push('\n');
            }
            _ => {}
        }
    }
    blocks
}

/// The block with each skipped command (a line, with its continuations) replaced by a no-op;
/// and the commands skipped with their reasons.
fn without_skipped(block: &str) -> (String, Vec<String>) {
    let (mut script, mut skipped) = (String::new(), Vec::new());
    let mut lines = block.lines();
    while let Some(first) = lines.next() {
        let mut command = first.to_string();
        while command.ends_with('\\') {
            command.push('\n');
            command.push_str(lines.next().unwrap_or_default());
        }
        match SKIPPED.iter().find(|(needle, _)| command.contains(needle)) {
            Some((_, why)) => {
                skipped.push(format!("{}: {why}", command.lines().next().unwrap_or_default()));
                script.push_str(":\n");
            }
            None => {
                script.push_str(&command);
                script.push('\n');
            }
        }
    }
    (script, skipped)
}

/// A folder laid out as the checkout's root, with the wrapper for the program.
fn workspace() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    // A folder is made there with its entries linked, so that a documented `scenes/../runs/…`
    // leads to this `runs/`, not the checkout's.
    let link_entries = |from: &Path, to: &Path| {
        for entry in std::fs::read_dir(from).unwrap() {
            let entry = entry.unwrap();
            std::os::unix::fs::symlink(entry.path(), to.join(entry.file_name())).unwrap();
        }
    };
    for entry in std::fs::read_dir(repo()).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name();
        if ["target", "runs", ".git"].contains(&name.to_str().unwrap_or_default()) {
            continue;
        }
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir(dir.path().join(&name)).unwrap();
            link_entries(&entry.path(), &dir.path().join(&name));
        } else {
            std::os::unix::fs::symlink(entry.path(), dir.path().join(&name)).unwrap();
        }
    }
    std::fs::create_dir_all(dir.path().join("target/release")).unwrap();
    std::fs::create_dir(dir.path().join("runs")).unwrap();
    let wrapper = dir.path().join("target/release/tandem");
    std::fs::write(&wrapper, WRAPPER.replace("REAL", env!("CARGO_BIN_EXE_tandem"))).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    dir
}

/// Runs a block there; the failure, if any, with what it printed.
fn run(dir: &Path, script: &str) -> Result<(), String> {
    let out = Command::new("bash")
        .args(["-euo", "pipefail", "-c", script])
        .current_dir(dir)
        .output()
        .expect("bash runs");
    if out.status.success() {
        return Ok(());
    }
    let tail = |b: &[u8]| {
        let s = String::from_utf8_lossy(b);
        s.lines()
            .rev()
            .take(12)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n")
    };
    Err(format!("exit {:?}\n{}\n{}", out.status.code(), tail(&out.stdout), tail(&out.stderr)))
}

fn documents() -> Vec<PathBuf> {
    let mut files = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

#[test]
fn every_command_the_readme_and_the_docs_show_runs() {
    let mut failures = Vec::new();
    let mut skipped = Vec::new();
    let mut blocks = 0;
    for file in documents() {
        let dir = workspace();
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        for (line, block) in sh_blocks(&std::fs::read_to_string(&file).unwrap()) {
            let (script, skips) = without_skipped(&block);
            skipped.extend(skips.into_iter().map(|s| format!("{name}:{line}: {s}")));
            blocks += 1;
            if let Err(e) = run(dir.path(), &script) {
                failures.push(format!("{name}:{line}:\n{block}{e}"));
            }
        }
    }
    eprintln!("{blocks} blocks run; skipped:\n{}", skipped.join("\n"));
    assert!(blocks >= 20, "only {blocks} ```sh blocks found");
    assert!(failures.is_empty(), "documented commands that fail:\n\n{}", failures.join("\n\n"));
}

#[test]
fn a_documented_key_that_is_renamed_fails_the_check() {
    let dir = workspace();
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let (_, block) = sh_blocks(&readme)
        .into_iter()
        .find(|(_, b)| b.contains("uav.flight.max_speed_mps"))
        .expect("the README sets a flight key");
    let line = block.lines().find(|l| l.contains("uav.flight.max_speed_mps")).unwrap();
    assert!(run(dir.path(), line).is_ok(), "the README's command fails as written: {line}");
    let renamed = line.replace("uav.flight.max_speed_mps", "uav.flight.top_speed_mps");
    let e = run(dir.path(), &renamed).expect_err("a renamed key passed");
    assert!(e.contains("exit Some(2)") && e.contains("top_speed_mps"), "{e}");
}
