//! `tandem tune --executor ray` on a local Ray instance (a head this test starts, 2 CPUs, in the
//! `make ray-env` environment): the same trials and overlay as the local executor for the same
//! seed; a Ray worker killed mid-run fails its trial, not the sweep; `--resume` runs it again and
//! ends where the uninterrupted sweep did.
mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{repo, tandem};

fn ray_python() -> PathBuf {
    let p = repo().join(".venv-ray/bin/python");
    assert!(
        p.is_file(),
        "{} is missing: `make ray-env` installs Ray (make test does it first)",
        p.display()
    );
    p
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A Ray head in the foreground (`--block`), stopped with the test.
struct Head(Child);

impl Head {
    fn start(temp: &Path) -> (Head, String) {
        let log_path = temp.with_extension("log");
        let log = std::fs::File::create(&log_path).unwrap();
        let port = free_port();
        let ray = ray_python().with_file_name("ray");
        let mut cmd = Command::new(ray);
        cmd.args([
            "start",
            "--head",
            "--block",
            "--num-cpus",
            "2",
            "--disable-usage-stats",
            "--include-dashboard",
            "false",
        ])
        .args(["--port", &port.to_string()])
        .args([
            "--dashboard-agent-listen-port",
            &free_port().to_string(),
            "--metrics-export-port",
            &free_port().to_string(),
        ])
        .arg("--temp-dir")
        .arg(temp)
        .stdout(log.try_clone().unwrap())
        .stderr(log);
        let mut head = Head(cmd.spawn().expect("ray start runs"));
        let address = format!("127.0.0.1:{port}");
        // Ready once its control store answers.
        let t0 = Instant::now();
        while std::net::TcpStream::connect(&address).is_err() {
            let log = || std::fs::read_to_string(&log_path).unwrap_or_default();
            assert!(head.0.try_wait().unwrap().is_none(), "ray start ended: {}", log());
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "the Ray head did not come up on {address}: {}",
                log()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
        (head, address)
    }
}

impl Drop for Head {
    fn drop(&mut self) {
        // SIGTERM: `ray start --block` stops its processes on it.
        let _ = Command::new("kill").arg(self.0.id().to_string()).status();
        let _ = self.0.wait();
    }
}

const SWEEP: [&str; 17] = [
    "tune",
    "--scenarios",
    "scenes/ci/indoor_handheld.toml",
    "--param",
    "tracker.noise.sigma_a=log:0.5..5",
    "--param",
    "tracker.gate.chi2=10..50",
    "--optimizer",
    "tpe",
    "--startup",
    "2",
    "--batch",
    "2",
    "--trials",
    "4",
    "--seeds",
    "1,2",
];

fn sweep(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = SWEEP.to_vec();
    let out = out.display().to_string();
    args.extend(["--set", "duration_s=1.5", "--holdout-seeds", "3", "--out", &out]);
    args.extend_from_slice(extra);
    tandem(&args)
}

fn ok(out: std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A Ray worker running `tandem score` (its process title while it runs the task).
fn busy_worker() -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.filter_map(Result::ok).find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        String::from_utf8_lossy(&cmdline).starts_with("ray::score").then_some(pid)
    })
}

#[test]
fn a_sweep_on_ray_gives_the_local_trials_and_survives_a_dead_worker() {
    let dir = tempfile::tempdir().unwrap();
    let (_head, address) = Head::start(&dir.path().join("ray"));
    let python = ray_python().display().to_string();
    let ray =
        ["--executor", "ray", "--ray-address", address.as_str(), "--ray-python", python.as_str()];
    let local = ok(sweep(&dir.path().join("local"), &[]));
    let on_ray = ok(sweep(&dir.path().join("ray-sweep"), &ray));
    let read = |d: &str, f: &str| std::fs::read_to_string(dir.path().join(d).join(f)).unwrap();
    assert_eq!(
        read("local", "trials.csv"),
        read("ray-sweep", "trials.csv"),
        "same seed, same trials, whichever executor"
    );
    let overlay = |d: &str| {
        read(d, "best.toml").lines().filter(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n")
    };
    assert_eq!(overlay("local"), overlay("ray-sweep"));
    assert_eq!(local["holdout_best_cost"], on_ray["holdout_best_cost"]);
    for png in ["history.png", "params.png"] {
        assert!(image::open(dir.path().join("ray-sweep").join(png)).is_ok(), "{png}");
    }

    // Kill the first Ray worker seen running a trial: that trial fails, the sweep goes on.
    let killed_out = dir.path().join("killed");
    let mut args: Vec<String> = SWEEP.iter().map(|s| s.to_string()).collect();
    args.extend(["--set", "duration_s=1.5", "--holdout-seeds", "3", "--out"].map(String::from));
    args.push(killed_out.display().to_string());
    args.extend(ray.iter().map(|s| s.to_string()));
    let child = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(&args)
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let pid = loop {
        if let Some(pid) = busy_worker() {
            break pid;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "no Ray worker ever ran a trial");
        std::thread::sleep(Duration::from_millis(20));
    };
    Command::new("kill").args(["-9", &pid.to_string()]).status().unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("a run failed, so its trial does"), "{err}");
    let csv = std::fs::read_to_string(killed_out.join("trials.csv")).unwrap();
    assert!(
        csv.lines().any(|l| l.split(',').nth(3) == Some("inf")),
        "the killed trial is recorded as failed: {csv}"
    );

    // Resumed, the failed trial runs again and the sweep ends as the uninterrupted one did.
    let resumed = tandem(&args.iter().map(String::as_str).chain(["--resume"]).collect::<Vec<_>>());
    ok(resumed);
    assert_eq!(
        std::fs::read_to_string(killed_out.join("trials.csv")).unwrap(),
        read("local", "trials.csv")
    );
}

#[test]
fn the_ray_executor_without_ray_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = sweep(dir.path(), &["--executor", "ray", "--ray-python", "/nonexistent/python"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--ray-python /nonexistent/python") && err.contains("make ray-env"),
        "{err}"
    );
}
