//! `tandem tune`: search scenario keys (the Kalman Q/R, the PID gains, any `--set` key) for the
//! lowest weighted cost over several scenarios and seeds, with a Latin hypercube or TPE
//! (optimizer.rs), its runs on this machine or on a Ray cluster (executor.rs). Trial 0 is the
//! scenarios' own values. The sweep goes in rounds of `--batch` trials; after each, trials.csv holds
//! every trial so far and sweep.json the arguments, so `--resume` picks an interrupted sweep up
//! where it stopped (trials that failed are run again). The best becomes an overlay TOML that
//! `tandem run --config` applies; baseline and best are then scored on held-out seeds; history.png
//! and params.png show the search.
pub mod executor;
mod optimizer;
mod param;
mod plots;
mod trials;

use std::path::PathBuf;

use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use sim::scenario::Scenario;

use crate::CliError;
use executor::Executor;
pub use optimizer::Kind as OptimizerKind;
use optimizer::Optimizer;
use param::{Param, Scale, expand, parse_weights};
use trials::{Sweep, Trial, csv_header, recorded, setting, write_csv};

/// Where a sweep's runs go.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ExecutorKind {
    /// `--jobs` processes at a time on this machine.
    Local,
    /// Each run a task on a Ray cluster.
    Ray,
}

#[derive(clap::Args)]
pub struct TuneArgs {
    /// Scenario files (a glob, e.g. 'scenes/ci/*.toml'); repeatable.
    #[arg(long = "scenarios", required = true)]
    pub scenarios: Vec<String>,
    /// KEY=LO..HI (linear), KEY=log:LO..HI or KEY=int:LO..HI; repeatable.
    #[arg(long = "param", required = true)]
    pub params: Vec<String>,
    /// Trials besides the scenarios' own values.
    #[arg(long, default_value_t = 50, value_parser = crate::cli::count::<1, 100_000>)]
    pub trials: usize,
    /// lhs: Latin hypercube (stratified random); tpe: Tree-structured Parzen Estimator.
    #[arg(long, value_enum, default_value = "lhs")]
    pub optimizer: OptimizerKind,
    /// TPE: the Latin-hypercube trials it starts from.
    #[arg(long, default_value_t = 10, value_parser = crate::cli::count::<1, 100_000>)]
    pub startup: usize,
    /// Trials proposed at a time; TPE learns from whole rounds, so the trials depend on it and
    /// the seed, not on --jobs or the executor.
    #[arg(long, default_value_t = 8, value_parser = crate::cli::count::<1, 1024>)]
    pub batch: usize,
    /// local: --jobs runs at a time on this machine; ray: each run a task on a Ray cluster.
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// Runs in parallel (local executor).
    #[arg(long, default_value_t = 2, value_parser = crate::cli::threads)]
    pub jobs: usize,
    /// The Ray cluster (ray executor): auto (the one `ray start` made here, or RAY_ADDRESS) or
    /// HOST:PORT.
    #[arg(long = "ray-address", default_value = "auto")]
    pub ray_address: String,
    /// The Python that has Ray (`make ray-env` installs it there).
    #[arg(long = "ray-python", default_value = ".venv-ray/bin/python")]
    pub ray_python: PathBuf,
    /// CPUs a run reserves on the Ray cluster.
    #[arg(long = "ray-cpus-per-run", default_value_t = 1.0, value_parser = crate::cli::cpus)]
    pub ray_cpus_per_run: f64,
    /// Scenario seeds each trial is scored on.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Seeds the baseline and the best are scored on afterwards.
    #[arg(long = "holdout-seeds", value_delimiter = ',')]
    pub holdout_seeds: Vec<u64>,
    /// SCORE_KEY=WEIGHT terms of the cost (default tracker.rmse_3d_m=1); repeatable.
    #[arg(long = "weight")]
    pub weights: Vec<String>,
    /// Overlay applied to every run (before --set), e.g. scenes/overlays/paper_tracker.toml;
    /// repeatable.
    #[arg(long = "config", value_name = "OVERLAY")]
    pub config: Vec<PathBuf>,
    /// Override applied to every run, e.g. --set duration_s=8.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed of the search itself.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder.
    #[arg(long, default_value = "runs/tune")]
    pub out: PathBuf,
    /// Continue the interrupted sweep in --out (same arguments): its recorded trials are kept.
    #[arg(long)]
    pub resume: bool,
}

/// The arguments that make a sweep what it is; `--resume` continues only a sweep with the same.
fn sweep_record(a: &TuneArgs, files: &[PathBuf]) -> serde_json::Value {
    json!({
        "scenarios": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "params": a.params,
        "trials": a.trials,
        "optimizer": a.optimizer.name(),
        "startup": a.startup,
        "batch": a.batch,
        "seeds": a.seeds,
        "weights": a.weights,
        "config": a.config.iter().map(|c| c.display().to_string()).collect::<Vec<_>>(),
        "set": a.set,
        "seed": a.seed,
    })
}

/// What a sweep writes into its folder (ray.log too, with the Ray executor).
const TUNE_FILES: [&str; 6] =
    ["sweep.json", "trials.csv", "best.toml", "history.png", "params.png", "ray.log"];

/// Written whole under another name and renamed: an interrupted sweep never leaves half a file.
pub(super) fn write_whole(path: &std::path::Path, text: String) -> Result<(), CliError> {
    Ok(crate::output::OutFile::prepare(path, "--out")?.write(text)?)
}

pub fn tune(a: TuneArgs) -> Result<(), CliError> {
    let (params, weights, files, config) = checked(&a)?;
    // Locked for the sweep: a second sweep into the folder is refused, not interleaved.
    let out = crate::output::OutDir::prepare(&a.out, "--out", &TUNE_FILES)?;
    let record = sweep_record(&a, &files);
    let header = csv_header(&params, &files, &a.seeds);
    let mut resumed = if a.resume {
        recorded(&a.out, &record, &header, params.len())?.into_iter()
    } else {
        Vec::new().into_iter()
    };
    write_whole(
        &a.out.join("sweep.json"),
        serde_json::to_string_pretty(&record).expect("JSON") + "\n",
    )?;

    let runs_per_setting = (files.len() * a.seeds.len()) as u64;
    let holdout_runs = if a.holdout_seeds.is_empty() {
        0
    } else {
        2 * (files.len() * a.holdout_seeds.len()) as u64
    };
    let bar = ProgressBar::new((a.trials as u64 + 1) * runs_per_setting + holdout_runs);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed_precise} (eta {eta})")
            .expect("a valid template"),
    );
    let executor = match a.executor {
        ExecutorKind::Local => Executor::local(a.jobs)?,
        ExecutorKind::Ray => {
            let exe = std::env::current_exe().context("finding the tandem executable")?;
            let log = a.out.join("ray.log");
            Executor::ray(&a.ray_python, &a.ray_address, a.ray_cpus_per_run, &exe, &log)?
        }
    };
    let mut sweep =
        Sweep { files: &files, config: &config, base: &a.set, weights: &weights, executor, bar };

    let (trials, reused) =
        search(&a, &params, &mut sweep, &header, &mut resumed, runs_per_setting)?;
    if reused > 0 {
        sweep.bar.suspend(|| {
            crate::console::note!(
                "resumed: {reused} of {} trials were already in trials.csv",
                trials.len()
            )
        });
    }

    let best = trials
        .iter()
        .enumerate()
        .filter(|(_, t)| t.cost().is_finite())
        .min_by(|x, y| x.1.cost().total_cmp(&y.1.cost()))
        .map(|(i, _)| i);
    let Some(best_i) = best else {
        return Err(CliError::Failed(anyhow!(
            "no trial has a cost: in each, a run failed (said above, as it happened) or a weighted key had no value (null, e.g. tracker.rmse_3d_m of a run that never locked); {} holds every trial",
            a.out.join("trials.csv").display()
        )));
    };

    let overlay = write_best(&a, &params, &trials, best_i, &files)?;
    let curves: Vec<(Option<Vec<f64>>, f64)> =
        trials.iter().map(|t| (t.u.is_some().then(|| t.values.clone()), t.cost())).collect();
    let plotted = plots::write(out.staging(), &params, &curves).map_err(CliError::Failed)?;
    out.commit(&plotted, &["history.png", "params.png"])?;

    let mut summary = json!({
        "optimizer": a.optimizer.name(),
        "trials": a.trials,
        "runs": (trials.len() - reused) as u64 * runs_per_setting,
        "baseline_cost": Some(trials[0].cost()).filter(|c| c.is_finite()),
        "best_trial": best_i,
        "best_cost": trials[best_i].cost(),
        "best": overlay,
        "trials_csv": a.out.join("trials.csv").display().to_string(),
        "overlay": a.out.join("best.toml").display().to_string(),
        "plots": plotted.iter().map(|p| a.out.join(p).display().to_string()).collect::<Vec<_>>(),
    });
    if !a.holdout_seeds.is_empty() {
        let held =
            sweep.evaluate(&[Vec::new(), setting(&params, &trials[best_i])], &a.holdout_seeds)?;
        let mean =
            |c: &Option<Vec<f64>>| c.as_ref().map(|c| c.iter().sum::<f64>() / c.len() as f64);
        summary["holdout_seeds"] = json!(a.holdout_seeds);
        summary["holdout_baseline_cost"] = json!(mean(&held[0]));
        summary["holdout_best_cost"] = json!(mean(&held[1]));
    }
    sweep.bar.finish_and_clear();
    crate::console::say!(
        "{}",
        serde_json::to_string_pretty(&summary).context("serialising the summary")?
    )?;
    if best_i == 0 {
        // A result, not an error: the scenarios' values are the best found.
        crate::console::note!("no trial beat the scenarios' own values; best.toml is empty");
    }
    Ok(())
}

/// The sweep's parameters, weights, scenario files and overlays (absolute: a Ray worker runs from
/// the same folder, but the names must not depend on it), each checked: every scenario loads
/// with the overlays and `--set`, and with each parameter at both ends of its range.
#[allow(clippy::type_complexity)]
fn checked(
    a: &TuneArgs,
) -> Result<(Vec<Param>, Vec<(String, f64)>, Vec<PathBuf>, Vec<PathBuf>), CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let params: Vec<Param> =
        a.params.iter().map(|p| Param::parse(p)).collect::<Result<_, _>>().map_err(bad)?;
    if params.is_empty() {
        return Err(bad("expected at least one --param KEY=RANGE".into()));
    }
    if a.seeds.is_empty() {
        return Err(bad("--seeds: expected at least one seed".into()));
    }
    let weights = parse_weights(&a.weights).map_err(bad)?;
    let files: Vec<PathBuf> = expand(&a.scenarios)
        .map_err(bad)?
        .into_iter()
        .map(|f| std::path::absolute(&f).unwrap_or(f))
        .collect();
    let config: Vec<PathBuf> =
        a.config.iter().map(|c| std::path::absolute(c).unwrap_or_else(|_| c.clone())).collect();
    for f in &files {
        Scenario::load_with(f, &config, &a.set)?;
    }
    // Every sampled value must load: check the range ends on every scenario before spending time.
    for f in &files {
        for p in &params {
            for v in [p.lo, p.hi] {
                let mut sets = a.set.clone();
                sets.push(p.setting(v));
                Scenario::load_with(f, &config, &sets)
                    .map_err(|e| bad(format!("--param {}: {e}", p.key)))?;
            }
        }
    }
    Ok((params, weights, files, config))
}

/// The trials, round by round, until `--trials` besides the baseline are scored (a resumed
/// sweep takes the recorded ones again); trials.csv is written after each round. Returns them
/// and how many were taken from the record.
fn search(
    a: &TuneArgs,
    params: &[Param],
    sweep: &mut Sweep,
    header: &[String],
    resumed: &mut std::vec::IntoIter<(Vec<String>, Vec<f64>)>,
    runs_per_setting: u64,
) -> Result<(Vec<Trial>, usize), CliError> {
    let mut optimizer = Optimizer::new(a.optimizer, params.len(), a.trials, a.startup, a.seed);
    let mut trials: Vec<Trial> = Vec::new();
    let mut reused = 0;
    while trials.len() < a.trials + 1 {
        // The first round also scores the scenarios' own values; the optimizer is not told them.
        let mut round: Vec<Trial> = Vec::new();
        if trials.is_empty() {
            round.push(Trial {
                u: None,
                values: vec![f64::NAN; params.len()],
                per_run: Vec::new(),
            });
        }
        for u in optimizer.ask(a.batch.min(a.trials + 1 - trials.len() - round.len())) {
            let values = params.iter().zip(&u).map(|(p, &x)| p.at(x)).collect();
            round.push(Trial { u: Some(u), values, per_run: Vec::new() });
        }
        // A resumed sweep takes each recorded trial that the optimizer asks for again, unless it
        // failed. Once one differs (TPE learnt otherwise from a failed trial run again), the
        // record ends there.
        let mut todo = Vec::new();
        for (k, t) in round.iter_mut().enumerate() {
            match resumed.next() {
                Some((values, per_run)) if values == t.written() => {
                    if per_run.len() as u64 == runs_per_setting {
                        t.per_run = per_run;
                        reused += 1;
                        sweep.bar.inc(runs_per_setting);
                    } else {
                        todo.push(k);
                    }
                }
                Some(_) => {
                    *resumed = Vec::new().into_iter();
                    todo.push(k);
                }
                None => todo.push(k),
            }
        }
        let settings: Vec<Vec<String>> = todo.iter().map(|&k| setting(params, &round[k])).collect();
        for (&k, per_run) in todo.iter().zip(sweep.evaluate(&settings, &a.seeds)?) {
            round[k].per_run = per_run.unwrap_or_default();
        }
        for t in &round {
            if let Some(u) = &t.u {
                optimizer.tell(u, t.cost());
            }
        }
        trials.extend(round);
        write_csv(&a.out.join("trials.csv"), header, &trials)?;
    }
    Ok((trials, reused))
}

/// best.toml: the best trial's setting as an overlay (empty when no trial beat the scenarios'
/// own values), with a header saying what it is and how to apply it.
fn write_best(
    a: &TuneArgs,
    params: &[Param],
    trials: &[Trial],
    best_i: usize,
    files: &[PathBuf],
) -> Result<toml::Table, CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let best_cost = trials[best_i].cost();
    // The overlay: the best setting as nested TOML tables.
    let mut overlay = toml::Table::new();
    if best_i > 0 {
        for (p, v) in params.iter().zip(&trials[best_i].values) {
            let value = match p.scale {
                Scale::Integer => toml::Value::Integer(*v as i64),
                _ => toml::Value::Float(*v),
            };
            sim::scenario::set_path(&mut overlay, &p.path, value)
                .map_err(|e| bad(format!("--param {}: {e}", p.key)))?;
        }
    }
    let header = format!(
        "# tandem tune: trial {best_i} of {} ({}), cost {best_cost:.6} on seeds {:?} of {}.\n# Apply it with: tandem run SCENARIO --config {}\n",
        a.trials,
        if best_i == 0 {
            "the scenarios' own values: no trial beat them".to_string()
        } else {
            a.optimizer.name().to_string()
        },
        a.seeds,
        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
        a.out.join("best.toml").display()
    );
    write_whole(
        &a.out.join("best.toml"),
        header + &toml::to_string(&overlay).context("serialising the overlay")?,
    )?;
    Ok(overlay)
}
