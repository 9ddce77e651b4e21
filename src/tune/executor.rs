//! Where a sweep's runs go. Each run is `tandem score --no-expect SCENARIO --set …` in a process of
//! its own, so one that crashes fails its trial, not the sweep. `Local` runs `--jobs` of them at a
//! time on this machine; `Ray` hands them to a Ray cluster as tasks through a small Python bridge
//! (ray_executor.py, started in the `make ray-env` virtual environment), one task a run, each a
//! `tandem score` process on whichever worker Ray picks. Outcomes come back in job order whatever
//! finished first.
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{Context, anyhow};
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde_json::json;

use crate::CliError;

pub struct Job {
    pub file: PathBuf,
    pub config: Vec<PathBuf>,
    pub sets: Vec<String>,
}

impl Job {
    fn args(&self) -> Vec<String> {
        let mut args =
            vec!["score".to_string(), "--no-expect".into(), self.file.display().to_string()];
        for c in &self.config {
            args.extend(["--config".to_string(), c.display().to_string()]);
        }
        for s in &self.sets {
            args.extend(["--set".to_string(), s.clone()]);
        }
        args
    }

    fn describe(&self) -> String {
        let config: String =
            self.config.iter().map(|c| format!(" --config {}", c.display())).collect();
        format!("{}{config} {}", self.file.display(), self.sets.join(" "))
    }
}

/// A run that gave no score: its input was bad (exit 2: the sweep stops, as every trial would
/// fail alike), or it failed (a crash, a lost worker: the trial fails).
pub enum RunError {
    BadInput(String),
    Failed(String),
}

pub type Outcome = Result<serde_json::Value, RunError>;

/// The outcome of a finished `tandem score` process.
fn outcome(job: &Job, code: Option<i32>, stdout: &[u8], stderr: &[u8]) -> Outcome {
    let err = String::from_utf8_lossy(stderr);
    let err = err.trim().trim_start_matches("error: ");
    match code {
        Some(0) => serde_json::from_slice(stdout).map_err(|e| {
            RunError::Failed(format!("{}: its score is not JSON ({e})", job.describe()))
        }),
        Some(2) => Err(RunError::BadInput(format!("{}: {err}", job.describe()))),
        Some(c) => Err(RunError::Failed(format!("{}: exit status {c} {err}", job.describe()))),
        None => Err(RunError::Failed(format!("{}: killed by a signal {err}", job.describe()))),
    }
}

pub enum Executor {
    Local(rayon::ThreadPool),
    Ray(RayBridge),
}

pub struct RayBridge {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    log: PathBuf,
}

/// Environment the runs need that a Ray worker's own environment may lack.
const FORWARDED: [&str; 9] = [
    "TANDEM_",
    "XDG_RUNTIME_DIR",
    "LD_LIBRARY_PATH",
    "ORT_",
    "MUJOCO",
    "VK_",
    "MESA_",
    "LP_NUM_THREADS",
    "RAYON_",
];

impl Executor {
    pub fn local(jobs: usize) -> Result<Executor, CliError> {
        Ok(Executor::Local(
            rayon::ThreadPoolBuilder::new()
                .num_threads(jobs)
                .build()
                .context("starting the worker threads")?,
        ))
    }

    /// Starts the bridge and connects it to the cluster at `address` ("auto": the one `ray start`
    /// made on this machine, or RAY_ADDRESS). Its messages go to `log`.
    pub fn ray(
        python: &Path,
        address: &str,
        cpus_per_run: f64,
        tandem: &Path,
        log: &Path,
    ) -> Result<Executor, CliError> {
        if !python.is_file() {
            return Err(CliError::BadInput(anyhow!(
                "--ray-python {}: not found; `make ray-env` installs Ray into .venv-ray",
                python.display()
            )));
        }
        let cwd = std::env::current_dir().context("finding the working folder")?;
        let log_file =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let mut child = Command::new(python)
            .arg("-c")
            .arg(include_str!("ray_executor.py"))
            .args(["--address", address, "--cpus-per-run", &cpus_per_run.to_string()])
            .arg("--tandem")
            .arg(tandem)
            .arg("--cwd")
            .arg(&cwd)
            .args(FORWARDED.iter().flat_map(|p| ["--forward", p]))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(log_file)
            .spawn()
            .with_context(|| format!("starting {}", python.display()))?;
        let stdin = child.stdin.take().expect("piped");
        let stdout = BufReader::new(child.stdout.take().expect("piped"));
        let mut bridge = RayBridge { child, stdin, stdout, log: log.to_path_buf() };
        let ready = bridge.message()?;
        if ready.get("ready").and_then(|r| r.as_bool()) != Some(true) {
            return Err(CliError::Failed(anyhow!("the Ray executor did not start: {ready}")));
        }
        Ok(Executor::Ray(bridge))
    }

    /// Runs every job; the progress bar moves as each one ends.
    pub fn run(&mut self, jobs: &[Job], bar: &ProgressBar) -> Result<Vec<Outcome>, CliError> {
        match self {
            Executor::Local(pool) => {
                let exe = std::env::current_exe().context("finding the tandem executable")?;
                Ok(pool.install(|| {
                    jobs.par_iter()
                        .map(|j| {
                            let o = match Command::new(&exe).args(j.args()).output() {
                                Ok(out) => outcome(j, out.status.code(), &out.stdout, &out.stderr),
                                Err(e) => Err(RunError::Failed(format!(
                                    "{}: cannot start tandem ({e})",
                                    j.describe()
                                ))),
                            };
                            bar.inc(1);
                            o
                        })
                        .collect()
                }))
            }
            Executor::Ray(bridge) => bridge.run(jobs, bar),
        }
    }
}

impl RayBridge {
    /// The bridge's next message; its end (Ray could not connect, a crash) is an error that
    /// quotes the end of its log.
    fn message(&mut self) -> Result<serde_json::Value, CliError> {
        let mut line = String::new();
        let n = self.stdout.read_line(&mut line).context("reading the Ray executor")?;
        if n == 0 {
            let status = self.child.wait().map(|s| s.to_string()).unwrap_or_default();
            let log = std::fs::read_to_string(&self.log).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().take(8).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            return Err(CliError::Failed(anyhow!(
                "the Ray executor stopped ({status}); the end of {}:\n{}",
                self.log.display(),
                tail.join("\n")
            )));
        }
        serde_json::from_str(&line)
            .with_context(|| format!("reading the Ray executor's message `{}`", line.trim()))
            .map_err(CliError::Failed)
    }

    fn run(&mut self, jobs: &[Job], bar: &ProgressBar) -> Result<Vec<Outcome>, CliError> {
        let request = json!({ "jobs": jobs.iter().enumerate().map(|(id, j)| json!({ "id": id, "args": j.args() })).collect::<Vec<_>>() });
        writeln!(self.stdin, "{request}")
            .and_then(|_| self.stdin.flush())
            .context("writing to the Ray executor")?;
        let mut outcomes: Vec<Option<Outcome>> = (0..jobs.len()).map(|_| None).collect();
        for _ in 0..jobs.len() {
            let m = self.message()?;
            let id = m["id"].as_u64().map(|i| i as usize).filter(|&i| i < jobs.len()).ok_or_else(
                || CliError::Failed(anyhow!("the Ray executor answered for no job: {m}")),
            )?;
            if outcomes[id].is_some() {
                return Err(CliError::Failed(anyhow!(
                    "the Ray executor answered twice for job {id}"
                )));
            }
            let job = &jobs[id];
            outcomes[id] = Some(match m.get("error").and_then(|e| e.as_str()) {
                // Ray lost the task: its worker or node died.
                Some(e) => Err(RunError::Failed(format!("{}: {e}", job.describe()))),
                None => {
                    let text = |k: &str| m[k].as_str().unwrap_or_default().as_bytes().to_vec();
                    outcome(
                        job,
                        m["code"].as_i64().map(|c| c as i32).filter(|c| *c >= 0),
                        &text("stdout"),
                        &text("stderr"),
                    )
                }
            });
            bar.inc(1);
        }
        Ok(outcomes.into_iter().map(|o| o.expect("every job answered once")).collect())
    }
}

/// The bridge is stopped and waited for, so that no process outlives the sweep (Ray cancels the
/// tasks of a driver that has gone).
impl Drop for RayBridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
