//! Hundreds of bad, edge and hostile inputs across every subcommand, each run as a user runs it:
//! devices, FIFOs, folders, links, huge, empty, binary and missing files where files are read;
//! devices, FIFOs, folders, trailing slashes and paths under files where files are written; every
//! numeric argument out of range or unparseable; scenario values of the wrong type or NaN; stdout
//! closed or full. None may panic or hang; each exits as the README promises, naming the flag,
//! file or key at fault; nothing hostile at an output path is replaced, and a refused run leaves
//! no folder behind. `cargo test --release --test hostile -- --nocapture` prints the count.
mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::repo;

struct Case {
    args: Vec<String>,
    exit: i32,
    /// Text stderr must hold (a flag, a file, a key).
    mention: String,
}

fn case(args: &[&str], exit: i32, mention: &str) -> Case {
    Case { args: args.iter().map(|s| s.to_string()).collect(), exit, mention: mention.into() }
}

fn run(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(args)
        .current_dir(repo())
        .stdin(Stdio::null())
        .output()
        .expect("tandem runs")
}

/// Files no command may read as its input: each with what an error about it must show.
fn hostile_inputs(dir: &Path) -> Vec<String> {
    let p = |n: &str| dir.join(n).display().to_string();
    std::fs::create_dir(dir.join("a_folder")).unwrap();
    std::fs::write(dir.join("empty.toml"), "").unwrap();
    std::fs::write(
        dir.join("garbage.bin"),
        (0..4096u32).map(|i| (i * 7919 % 251) as u8).collect::<Vec<_>>(),
    )
    .unwrap();
    std::fs::write(dir.join("not_utf8.toml"), [0x73, 0x3d, 0xff, 0xfe, 0x0a]).unwrap();
    std::fs::write(dir.join("bad.toml"), "scene = = \"x\"\n[[uav]\n").unwrap();
    std::fs::write(dir.join("json.toml"), "{\"scene\": 1}\n").unwrap();
    // Larger than any text input may be (sparse: no disk used).
    std::fs::File::create(dir.join("huge.toml")).unwrap().set_len(64 << 20).unwrap();
    let fifo = std::ffi::CString::new(p("a_fifo")).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo only creates the node.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o644) }, 0);
    std::os::unix::fs::symlink(p("loop_b"), p("loop_a")).unwrap();
    std::os::unix::fs::symlink(p("loop_a"), p("loop_b")).unwrap();
    let mut v: Vec<String> = [
        "a_folder",
        "empty.toml",
        "garbage.bin",
        "not_utf8.toml",
        "bad.toml",
        "json.toml",
        "huge.toml",
        "a_fifo",
        "loop_a",
        "missing.toml",
    ]
    .iter()
    .map(|n| p(n))
    .collect();
    v.extend(["/dev/zero", "/dev/null", "/dev/urandom"].map(String::from));
    v
}

/// What is at an output path that must not be replaced, or a path that cannot be a file or folder.
fn hostile_outputs(dir: &Path) -> Vec<String> {
    let p = |n: &str| dir.join(n).display().to_string();
    std::fs::create_dir(dir.join("out_folder")).unwrap();
    std::fs::write(dir.join("out_file"), "keep").unwrap();
    std::os::unix::fs::symlink("/dev/null", p("link_to_null")).unwrap();
    let fifo = std::ffi::CString::new(p("out_fifo")).unwrap();
    // SAFETY: as above.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o644) }, 0);
    vec![
        "/dev/null".into(),
        "/dev/zero".into(),
        p("out_fifo"),
        p("link_to_null"),
        p("out_file") + "/under_a_file",
        p("missing_folder") + "/",
    ]
}

fn cases(dir: &Path) -> Vec<Case> {
    let t = |n: &str| dir.join(n).display().to_string();
    let fresh = t("fresh_out");
    let follow = "scenes/outdoor_follow.toml";
    let mut v = Vec::new();

    // Input files, at every place a command reads one (the topics file is read before the bag).
    let no_bag = t("in/absent.mcap");
    for f in hostile_inputs(&dir.join("in")) {
        let f = f.as_str();
        // An empty overlay is a valid one (it changes nothing).
        let overlay = !f.ends_with("empty.toml");
        for args in [
            vec!["run", f, "--out", &fresh],
            vec!["score", f],
            vec!["snapshot", f, "--time", "0.1", "--out", &fresh],
            vec!["calibrate", f, "--out", &t("fresh_cal/e.toml")],
            vec!["budget", f, "--out", &t("fresh_budget/b.json")],
            vec!["run", follow, "--config", f, "--out", &fresh],
            vec!["score", follow, "--config", f],
            vec!["budget", follow, "--config", f, "--out", &t("fresh_budget/b.json")],
            vec!["stress", "--flights", "1", "--config", f],
            vec!["track", f, "--out", &fresh],
            vec!["track", &no_bag, "--topics", f, "--out", &fresh],
            vec!["bench", "physics", "--scene", f, "--seconds", "0.1"],
            vec!["bench", "sensors", "--scene", f, "--rays", "10"],
            vec!["bench", "loop", "--scenario", f, "--seconds", "0.1"],
            vec!["bench", "tracker", "--scenario", f, "--seconds", "0.1"],
            vec!["tune", "--scenarios", f, "--param", "tracker.gate.chi2=8..60", "--out", &fresh],
            vec!["eval-detector", "--data", f, "--sizes", "320"],
        ] {
            if !overlay && args.contains(&"--config") {
                continue;
            }
            let shown = if f.starts_with("/dev/") { f } else { "in/" };
            v.push(case(&args, 2, shown));
        }
        // Files a scenario names.
        for key in ["scene", "uav.flight.file", "perception.extrinsic", "detector.model"] {
            let flight = if key == "uav.flight.file" {
                vec!["--set", "uav.flight={kind=\"replay\",file=\"x.csv\",rate_hz=30.0}"]
            } else {
                vec![]
            };
            let set = format!("{key}=\"{f}\"");
            let mut args = vec!["score", follow];
            args.extend(flight);
            args.extend(["--set", &set]);
            // The key when the file cannot be read, the file when what it holds is wrong.
            v.push(case(&args, 2, if f.starts_with("/dev/") { f } else { "in/" }));
        }
    }
    // data: paths stay in the data directory.
    for path in ["data:../secret.csv", "data:/etc/passwd", "data:gta-indoor/../../x.csv", "data:"] {
        let set = format!("uav.flight={{kind=\"replay\",file=\"{path}\",rate_hz=30.0}}");
        v.push(case(&["score", follow, "--set", &set], 2, "uav.flight.file"));
        for key in ["scene", "perception.extrinsic", "detector.model", "lidar.pattern_file"] {
            let set = format!("{key}=\"{path}\"");
            v.push(case(&["score", follow, "--set", &set], 2, key));
        }
    }
    // Scenes naming files MuJoCo must not read: a FIFO (it would wait forever), a device, a
    // folder, and an include of itself.
    let vicon = std::fs::read_to_string(repo().join("scenes/indoor_vicon.xml"))
        .unwrap()
        .replace("file=\"models/", &format!("file=\"{}/", repo().join("scenes/models").display()));
    let f330 = format!("<include file=\"{}/f330.xml\"/>", repo().join("scenes/models").display());
    assert!(vicon.contains(&f330), "the VICON room includes the F330");
    for (name, extra) in [
        ("includes_fifo.xml", format!("<include file=\"{}\"/>", t("in/a_fifo"))),
        ("includes_zero.xml", "<include file=\"/dev/zero\"/>".to_string()),
        ("includes_folder.xml", format!("<include file=\"{}\"/>", t("in/a_folder"))),
        ("includes_itself.xml", format!("<include file=\"{}\"/>", t("in/includes_itself.xml"))),
    ] {
        let scene = t(&format!("in/{name}"));
        std::fs::write(&scene, vicon.replace(&f330, &format!("{f330}{extra}"))).unwrap();
        let set = format!("scene=\"{scene}\"");
        v.push(case(&["score", follow, "--set", &set], 2, name));
        v.push(case(&["bench", "physics", "--scene", &scene, "--seconds", "0.1"], 2, name));
    }
    // Models that are ONNX but not a detector.
    for m in ["identity", "int_input", "two_inputs"] {
        let set = format!("detector.model=\"../tests/fixtures/{m}.onnx\"");
        v.push(case(&["score", follow, "--set", &set], 2, "not a detector"));
    }

    // Output paths, for every command that writes.
    for o in hostile_outputs(&dir.join("outs")) {
        let o = o.as_str();
        for (args, flag) in [
            (vec!["run", follow, "--out", o], "--out"),
            (vec!["run", follow, "--out", &fresh, "--rerun", o], "--rerun"),
            (vec!["run", follow, "--out", &fresh, "--mcap", o], "--mcap"),
            (vec!["snapshot", follow, "--time", "0.1", "--out", o], "--out"),
            (vec!["calibrate", "scenes/calibrate.toml", "--out", o], "--out"),
            (vec!["scene", "--kind", "indoor", "--seed", "1", "--out", o], "--out"),
            (vec!["budget", follow, "--out", o], "--out"),
            (
                vec![
                    "tune",
                    "--scenarios",
                    follow,
                    "--param",
                    "tracker.gate.chi2=8..60",
                    "--out",
                    o,
                ],
                "--out",
            ),
            (vec!["dataset", "--n", "1", "--out", o], "--out"),
            (vec!["eval-detector", "--data", "tests/fixtures", "--sheet", o], "--sheet"),
        ] {
            // A folder output given a file name's trailing slash is fine: it is a folder.
            let is_dir_output = args.windows(2).any(|w| w[0] == "--out" && w[1] == o)
                && matches!(args[0], "run" | "snapshot" | "tune" | "dataset");
            if is_dir_output && o.ends_with('/') {
                continue;
            }
            v.push(case(&args, 2, flag));
        }
    }
    // Two outputs at one path, or an output over an input.
    let same = t("same.bin");
    v.push(case(&["run", follow, "--out", &fresh, "--rerun", &same, "--mcap", &same], 2, "--mcap"));
    let score = format!("{fresh}/score.json");
    v.push(case(&["run", follow, "--out", &fresh, "--rerun", &score], 2, "--rerun"));
    v.push(case(&["run", follow, "--out", &fresh, "--mcap", &fresh], 2, "--mcap"));
    v.push(case(&["run", follow, "--out", &fresh, "--rerun", follow], 2, "scenario"));
    v.push(case(
        &["calibrate", "scenes/calibrate.toml", "--out", "scenes/calibrate.toml"],
        2,
        "--out",
    ));
    v.push(case(&["budget", follow, "--out", follow], 2, "--out"));

    // Every numeric argument, unparseable or out of range.
    let bad_numbers = ["-1", "abc", "nan", "inf", "", "1e400", "99999999999999999999999", " 5"];
    let tune_base = ["tune", "--scenarios", follow, "--param", "tracker.gate.chi2=8..60"];
    let fresh_scene = t("fresh_scene.xml");
    let numeric: Vec<(Vec<&str>, &str)> = vec![
        (vec!["stress"], "--flights"),
        (vec!["stress"], "--start"),
        (vec!["stress"], "--seed"),
        (vec!["stress"], "--duration-s"),
        (vec!["dataset", "--out", &fresh], "--n"),
        (vec!["dataset", "--out", &fresh], "--seed"),
        (vec!["dataset", "--out", &fresh], "--background-fraction"),
        (vec!["dataset", "--out", &fresh], "--min-distance"),
        (vec!["dataset", "--out", &fresh], "--max-distance"),
        (vec!["dataset", "--out", &fresh], "--generated"),
        (vec!["dataset", "--out", &fresh], "--generated-share"),
        (vec!["eval-detector", "--data", "tests/fixtures"], "--sizes"),
        (vec!["eval-detector", "--data", "tests/fixtures"], "--threads"),
        (vec!["eval-detector", "--data", "tests/fixtures"], "--gate"),
        (tune_base.to_vec(), "--trials"),
        (tune_base.to_vec(), "--startup"),
        (tune_base.to_vec(), "--batch"),
        (tune_base.to_vec(), "--jobs"),
        (tune_base.to_vec(), "--ray-cpus-per-run"),
        (tune_base.to_vec(), "--seed"),
        (tune_base.to_vec(), "--seeds"),
        (tune_base.to_vec(), "--holdout-seeds"),
        (vec!["budget", follow], "--jobs"),
        (vec!["bench", "physics"], "--seconds"),
        (vec!["bench", "sensors"], "--rays"),
        (vec!["bench", "loop"], "--seconds"),
        (vec!["bench", "loop"], "--seed"),
        (vec!["bench", "tracker"], "--seconds"),
        (vec!["bench", "tracker"], "--repeats"),
        (vec!["snapshot", follow, "--out", &fresh], "--time"),
        (vec!["scene", "--kind", "outdoor", "--out", &fresh_scene], "--seed"),
    ];
    for (base, flag) in &numeric {
        for n in bad_numbers {
            let mut args = base.clone();
            args.extend([flag, n]);
            // clap takes `-1` for a flag of its own, and names it.
            v.push(case(&args, 2, if n == "-1" { "'-1'" } else { flag }));
        }
    }
    // Arguments a command does not take.
    v.push(case(&["schema", "extra"], 2, "unexpected argument"));
    v.push(case(&["schema", "--out", "x"], 2, "unexpected argument"));
    v.push(case(&["run"], 2, "SCENARIO"));
    v.push(case(&["nonsense"], 2, "unrecognized subcommand"));
    // Counts that would overflow or mean nothing.
    v.push(case(&["stress", "--start", "18446744073709551615"], 2, "--start"));
    v.push(case(&["stress", "--flights", "0"], 2, "--flights"));
    v.push(case(&["eval-detector", "--data", "tests/fixtures", "--sizes", "100000"], 2, "--sizes"));
    v.push(case(&["eval-detector", "--data", "tests/fixtures", "--sizes", "33"], 2, "--sizes"));
    v.push(case(&["bench", "loop", "--seconds", "1e9"], 2, "--seconds"));

    // Scenario values: wrong types and NaN at every numeric key of shipped scenarios.
    fn walk(t: &toml::Table, at: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
            match v {
                toml::Value::Table(inner) => walk(inner, &key, out),
                toml::Value::Float(_) | toml::Value::Integer(_) => out.push(key),
                _ => {}
            }
        }
    }
    let mut keyed = 0;
    for scenario in [follow, "scenes/indoor_tracking.toml", "scenes/ci/indoor_handheld.toml"] {
        let table: toml::Table =
            std::fs::read_to_string(repo().join(scenario)).unwrap().parse().unwrap();
        let mut numeric_keys = Vec::new();
        walk(&table, "", &mut numeric_keys);
        keyed += numeric_keys.len();
        // Within a table tagged by `kind` serde names the table, not the key in it.
        let tagged = |key: &str| {
            let parts: Vec<&str> = key.split('.').collect();
            (1..parts.len())
                .find(|&n| {
                    let mut t = Some(&table);
                    for p in &parts[..n] {
                        t = t.and_then(|t| t.get(*p)).and_then(toml::Value::as_table);
                    }
                    t.is_some_and(|t| t.contains_key("kind"))
                })
                .map_or(key.to_string(), |n| parts[..n].join("."))
        };
        for key in &numeric_keys {
            for value in ["nan", "\"x\"", "{a=1}", "[]", "true"] {
                let set = format!("{key}={value}");
                let named = tagged(key);
                let args = ["score", scenario, "--set", "duration_s=0.2", "--set", &set];
                v.push(case(&args, 2, &named));
            }
        }
    }
    assert!(keyed >= 20, "only {keyed} numeric keys");
    // Keys a tagged table does not have.
    for set in [
        "rig={kind=\"ugv\",speed=3}",
        "uav.flight={kind=\"hover\",position=[0,0,1],radius_m=2}",
        "ugv.pose_source={kind=\"vicon\",drift_per_m=1}",
        "tracker.gate={kind=\"mahalanobis\",chi2=9,m2=1}",
    ] {
        v.push(case(&["score", follow, "--set", set], 2, "unknown field"));
    }
    // Cross-field checks blamed on the value that broke them.
    for (set, key) in [
        ("lidar.blind_zone_m=500", "lidar.blind_zone_m"),
        ("tracker.lost_sigma_m=0.1", "tracker.lost_sigma_m"),
        ("tracker.search_radius_m=5", "tracker.search_radius_m"),
        ("detector.rate_hz=0", "above 0"),
    ] {
        v.push(case(&["score", follow, "--set", set], 2, key));
    }
    v
}

#[test]
fn hostile_inputs_and_outputs_are_refused_without_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    for d in ["in", "outs"] {
        std::fs::create_dir(dir.path().join(d)).unwrap();
    }
    let all = cases(dir.path());
    let distinct: std::collections::HashSet<&Vec<String>> = all.iter().map(|c| &c.args).collect();
    assert!(distinct.len() >= 400, "only {} distinct cases", distinct.len());
    let next = AtomicUsize::new(0);
    let failures = std::sync::Mutex::new(Vec::new());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).min(8);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(c) = all.get(i) else { break };
                    // Each case its own fresh paths: cases run in parallel, and a folder is
                    // locked while a run writes into it.
                    let args: Vec<String> =
                        c.args.iter().map(|a| a.replace("fresh_", &format!("fresh{i}_"))).collect();
                    let started = std::time::Instant::now();
                    let out = run(&args);
                    let took = started.elapsed().as_secs_f64();
                    if took > 3.0 {
                        println!("{took:.1} s: {:?}", c.args);
                    }
                    let err = String::from_utf8_lossy(&out.stderr);
                    let problem = if err.contains("panicked") || err.contains("RUST_BACKTRACE") {
                        Some("panicked".to_string())
                    } else if out.status.code() != Some(c.exit) {
                        Some(format!("exit {:?}, expected {}", out.status.code(), c.exit))
                    } else if !err.contains(&c.mention) {
                        Some(format!("stderr does not name `{}`", c.mention))
                    } else {
                        None
                    };
                    if let Some(p) = problem {
                        failures.lock().unwrap().push(format!("{:?}: {p}\n{err}", c.args));
                    }
                }
            });
        }
    });
    println!("{} cases ({} distinct)", all.len(), distinct.len());
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        all.len(),
        failures.join("\n")
    );

    // Nothing hostile at an output path was replaced, and no refused run left its folder.
    use std::os::unix::fs::FileTypeExt;
    let meta = |p: &str| std::fs::symlink_metadata(p).unwrap().file_type();
    assert!(meta("/dev/null").is_char_device() && meta("/dev/zero").is_char_device());
    let outs = dir.path().join("outs");
    assert!(meta(outs.join("out_fifo").to_str().unwrap()).is_fifo());
    assert!(meta(outs.join("link_to_null").to_str().unwrap()).is_symlink());
    assert_eq!(std::fs::read_to_string(outs.join("out_file")).unwrap(), "keep");
    for e in std::fs::read_dir(dir.path()).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with("fresh") && name != "same.bin", "a refused run left {name}");
    }
    assert!(!outs.join("missing_folder").exists(), "a refused run made a folder");
}

/// stdout closed early (`| head`) ends the program silently as SIGPIPE would; a full disk is
/// one error line and exit 1.
#[test]
fn a_closed_or_full_stdout_ends_quietly_or_with_an_error_line() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.xml").display().to_string();
    let commands: [&[&str]; 3] = [
        &["schema"],
        &["scene", "--kind", "indoor", "--seed", "2", "--out", &scene],
        &["score", "scenes/indoor_hover.toml", "--set", "duration_s=0.2", "--no-expect"],
    ];
    // Containers without /dev/full cannot show a full disk this way (opening it would make a file).
    use std::os::unix::fs::FileTypeExt;
    let full_device = std::fs::metadata("/dev/full").is_ok_and(|m| m.file_type().is_char_device());
    if !full_device {
        println!("no /dev/full device here: the full-disk half is not run");
    }
    for args in commands {
        if full_device {
            let full = Command::new(env!("CARGO_BIN_EXE_tandem"))
                .args(args)
                .current_dir(repo())
                .stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&full.stderr);
            assert_eq!(full.status.code(), Some(1), "{args:?} to /dev/full: {err}");
            let quiet = !err.contains("panicked");
            assert!(err.contains("writing to standard output") && quiet, "{err}");
        }

        let mut child = Command::new(env!("CARGO_BIN_EXE_tandem"))
            .args(args)
            .current_dir(repo())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone before the first line
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{args:?}: {:?} {err}", out.status);
        assert!(!err.contains("panicked") && !err.contains("error:"), "{args:?}: {err}");
    }
}
