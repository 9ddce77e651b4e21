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
mod plots;

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use sim::scenario::Scenario;

use crate::CliError;
use executor::{Executor, Job, RunError};
pub use optimizer::Kind as OptimizerKind;
use optimizer::Optimizer;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scale {
    Linear,
    Log,
    Integer,
}

#[derive(Clone, Debug)]
struct Param {
    key: String,
    path: sim::scenario::KeyPath,
    lo: f64,
    hi: f64,
    scale: Scale,
}

impl Param {
    /// `KEY=LO..HI`, `KEY=log:LO..HI` or `KEY=int:LO..HI`.
    fn parse(s: &str) -> Result<Param, String> {
        let (key, range) = s.split_once('=').ok_or_else(|| {
            format!("--param `{s}`: expected KEY=LO..HI, KEY=log:LO..HI or KEY=int:LO..HI")
        })?;
        let (scale, range) = match range.split_once(':') {
            Some(("log", r)) => (Scale::Log, r),
            Some(("int", r)) => (Scale::Integer, r),
            Some((other, _)) => {
                return Err(format!(
                    "--param `{s}`: unknown scale `{other}` (expected log: or int:)"
                ));
            }
            None => (Scale::Linear, range),
        };
        let (lo, hi) = range
            .split_once("..")
            .ok_or_else(|| format!("--param `{s}`: expected a range LO..HI"))?;
        let num = |v: &str| {
            v.trim().parse::<f64>().map_err(|_| format!("--param `{s}`: `{v}` is not a number"))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!("--param `{s}`: expected LO < HI"));
        }
        if matches!(scale, Scale::Log) && lo <= 0.0 {
            return Err(format!("--param `{s}`: a log range needs LO > 0"));
        }
        if matches!(scale, Scale::Integer) && (lo.fract() != 0.0 || hi.fract() != 0.0) {
            return Err(format!(
                "--param `{s}`: an int range needs whole-number bounds, e.g. int:2..5"
            ));
        }
        let path = sim::scenario::parse_key(key.trim()).map_err(|e| format!("--param {e}"))?;
        Ok(Param { key: key.trim().to_string(), path, lo, hi, scale })
    }

    /// The value at a fraction u ∈ [0, 1) of the range.
    fn at(&self, u: f64) -> f64 {
        match self.scale {
            Scale::Linear => self.lo + u * (self.hi - self.lo),
            Scale::Log => (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp(),
            Scale::Integer => (self.lo + u * (self.hi - self.lo + 1.0)).floor().min(self.hi),
        }
    }

    fn setting(&self, v: f64) -> String {
        match self.scale {
            Scale::Integer => format!("{}={}", self.key, v as i64),
            _ => format!("{}={v:e}", self.key),
        }
    }
}

fn parse_weights(ws: &[String]) -> Result<Vec<(String, f64)>, String> {
    if ws.is_empty() {
        return Ok(vec![("tracker.rmse_3d_m".into(), 1.0)]);
    }
    ws.iter()
        .map(|w| {
            let (k, v) = w
                .split_once('=')
                .ok_or_else(|| format!("--weight `{w}`: expected SCORE_KEY=WEIGHT"))?;
            let v: f64 =
                v.trim().parse().map_err(|_| format!("--weight `{w}`: `{v}` is not a number"))?;
            if !v.is_finite() || v < 0.0 {
                return Err(format!("--weight `{w}`: expected a non-negative weight"));
            }
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

/// The scenario files a glob names, sorted.
fn expand(globs: &[String]) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    for g in globs {
        let matched: Vec<PathBuf> = glob::glob(g)
            .map_err(|e| format!("--scenarios `{g}`: {e}"))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect();
        if matched.is_empty() {
            return Err(format!("--scenarios `{g}`: no scenario file matches"));
        }
        files.extend(matched);
    }
    files.sort();
    files.dedup();
    Ok(files)
}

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
    #[arg(long, default_value_t = 50)]
    pub trials: usize,
    /// lhs: Latin hypercube (stratified random); tpe: Tree-structured Parzen Estimator.
    #[arg(long, value_enum, default_value = "lhs")]
    pub optimizer: OptimizerKind,
    /// TPE: the Latin-hypercube trials it starts from.
    #[arg(long, default_value_t = 10)]
    pub startup: usize,
    /// Trials proposed at a time; TPE learns from whole rounds, so the trials depend on it and
    /// the seed, not on --jobs or the executor.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// local: --jobs runs at a time on this machine; ray: each run a task on a Ray cluster.
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// Runs in parallel (local executor).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// The Ray cluster (ray executor): auto (the one `ray start` made here, or RAY_ADDRESS) or
    /// HOST:PORT.
    #[arg(long = "ray-address", default_value = "auto")]
    pub ray_address: String,
    /// The Python that has Ray (`make ray-env` installs it there).
    #[arg(long = "ray-python", default_value = ".venv-ray/bin/python")]
    pub ray_python: PathBuf,
    /// CPUs a run reserves on the Ray cluster.
    #[arg(long = "ray-cpus-per-run", default_value_t = 1.0)]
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

/// One trial: its unit-cube point (none for the baseline), its values and its cost per run.
struct Trial {
    u: Option<Vec<f64>>,
    values: Vec<f64>,
    /// Scenario × seed, in the CSV's column order; empty when the trial failed.
    per_run: Vec<f64>,
}

impl Trial {
    /// Its values as trials.csv writes them (the baseline's as `scenario`), which a resumed
    /// sweep compares with what the optimizer asks again.
    fn written(&self) -> Vec<String> {
        if self.u.is_none() {
            vec!["scenario".into(); self.values.len()]
        } else {
            self.values.iter().map(|v| format!("{v}")).collect()
        }
    }

    fn cost(&self) -> f64 {
        if self.per_run.is_empty() {
            f64::INFINITY
        } else {
            self.per_run.iter().sum::<f64>() / self.per_run.len() as f64
        }
    }
}

/// One run's weighted cost, and whether its score had any of the weighted keys; a weighted key
/// the score lacks contributes nothing.
fn run_cost(score: &serde_json::Value, weights: &[(String, f64)]) -> (f64, bool) {
    let mut cost = 0.0;
    let mut found = false;
    for (k, w) in weights {
        match k.split('.').try_fold(score, |v, part| v.get(part)) {
            // The run could not give it (no estimate at all): the worst cost there is.
            Some(v) if v.is_null() => {
                cost = f64::INFINITY;
                found = true;
            }
            Some(v) => {
                if let Some(v) = v.as_f64() {
                    cost += w * v;
                    found = true;
                }
            }
            None => {}
        }
    }
    (cost, found)
}

struct Sweep<'a> {
    files: &'a [PathBuf],
    config: &'a [PathBuf],
    base: &'a [String],
    weights: &'a [(String, f64)],
    executor: Executor,
    bar: ProgressBar,
}

impl Sweep<'_> {
    /// Each setting's cost per scenario × seed; `None` for a setting with a failed run (the reason
    /// printed). A run with bad input stops the sweep.
    fn evaluate(
        &mut self,
        settings: &[Vec<String>],
        seeds: &[u64],
    ) -> Result<Vec<Option<Vec<f64>>>, CliError> {
        let mut jobs = Vec::new();
        for setting in settings {
            for f in self.files {
                for s in seeds {
                    let mut sets = self.base.to_vec();
                    sets.extend(setting.iter().cloned());
                    sets.push(format!("seed={s}"));
                    jobs.push(Job { file: f.clone(), config: self.config.to_vec(), sets });
                }
            }
        }
        let mut outcomes = self.executor.run(&jobs, &self.bar)?.into_iter();
        let mut costs = Vec::new();
        for _ in settings {
            let mut per_run = Some(Vec::new());
            for f in self.files {
                let mut found_any = false;
                for _ in seeds {
                    match outcomes.next().expect("one outcome a job") {
                        Ok(score) => {
                            let (c, found) = run_cost(&score, self.weights);
                            found_any |= found;
                            if let Some(p) = &mut per_run {
                                p.push(c);
                            }
                        }
                        Err(RunError::BadInput(e)) => return Err(CliError::BadInput(anyhow!(e))),
                        Err(RunError::Failed(e)) => {
                            self.bar.suspend(|| eprintln!("a run failed, so its trial does: {e}"));
                            found_any = true;
                            per_run = None;
                        }
                    }
                }
                if !found_any {
                    let keys: Vec<&str> = self.weights.iter().map(|w| w.0.as_str()).collect();
                    return Err(CliError::BadInput(anyhow!(
                        "{}: its score has none of the weighted keys ({})",
                        f.display(),
                        keys.join(", ")
                    )));
                }
            }
            costs.push(per_run);
        }
        Ok(costs)
    }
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

fn csv_header(params: &[Param], files: &[PathBuf], seeds: &[u64]) -> Vec<String> {
    let mut h = vec!["trial".to_string()];
    h.extend(params.iter().map(|p| p.key.clone()));
    h.push("cost".into());
    for f in files {
        for s in seeds {
            h.push(format!(
                "{}@seed{s}",
                f.file_stem().map_or(String::new(), |n| n.to_string_lossy().into_owned())
            ));
        }
    }
    h
}

fn write_csv(path: &Path, header: &[String], trials: &[Trial]) -> Result<(), CliError> {
    let mut csv = header.join(",") + "\n";
    for (i, t) in trials.iter().enumerate() {
        let id = if i == 0 { "baseline".to_string() } else { i.to_string() };
        csv += &format!(
            "{id},{},{}{}\n",
            t.written().join(","),
            t.cost(),
            t.per_run.iter().map(|c| format!(",{c}")).collect::<String>()
        );
    }
    // Written whole under another name and renamed: an interrupted sweep never leaves half a file.
    let file = crate::output::OutFile::prepare(path, "--out")?;
    std::fs::write(file.partial(), csv)
        .with_context(|| format!("writing {}", file.partial().display()))?;
    Ok(file.commit()?)
}

/// A trial an interrupted sweep recorded: its values as written, its cost per run (empty if it failed).
type Recorded = (Vec<String>, Vec<f64>);

fn recorded(
    out: &Path,
    record: &serde_json::Value,
    header: &[String],
    n_params: usize,
) -> Result<Vec<Recorded>, CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let sweep_json = out.join("sweep.json");
    let text = std::fs::read_to_string(&sweep_json).map_err(|e| {
        bad(format!(
            "--resume: cannot read {} ({e}); is {} a sweep's folder?",
            sweep_json.display(),
            out.display()
        ))
    })?;
    let was: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("--resume: {} is not JSON ({e})", sweep_json.display())))?;
    let differ: Vec<String> = record
        .as_object()
        .expect("an object")
        .iter()
        .filter(|(k, v)| was.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            format!(
                "{k} (was {}, now {v})",
                was.get(k.as_str()).unwrap_or(&serde_json::Value::Null)
            )
        })
        .collect();
    if !differ.is_empty() {
        return Err(bad(format!(
            "--resume: {} was another sweep: {}; resume with its arguments or use a new --out",
            sweep_json.display(),
            differ.join(", ")
        )));
    }
    let path = out.join("trials.csv");
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(&path)
        .map_err(|e| bad(format!("--resume: cannot read {} ({e})", path.display())))?;
    let got: Vec<String> = reader
        .headers()
        .map_err(|e| bad(format!("--resume: {}: {e}", path.display())))?
        .iter()
        .map(String::from)
        .collect();
    if got != header {
        return Err(bad(format!(
            "--resume: {}: expected the columns {}, found {}",
            path.display(),
            header.join(","),
            got.join(",")
        )));
    }
    let mut rows = Vec::new();
    for (line, r) in reader.records().enumerate() {
        let r = r.map_err(|e| bad(format!("--resume: {}: {e}", path.display())))?;
        let expected_id = if line == 0 { "baseline".to_string() } else { line.to_string() };
        if r.get(0) != Some(expected_id.as_str()) {
            return Err(bad(format!(
                "--resume: {} line {}: expected trial `{expected_id}`",
                path.display(),
                line + 2
            )));
        }
        let values: Vec<String> =
            (1..=n_params).map(|k| r.get(k).unwrap_or_default().to_string()).collect();
        let per_run: Vec<f64> = r
            .iter()
            .skip(n_params + 2)
            .map(|c| {
                c.parse::<f64>().map_err(|_| {
                    bad(format!(
                        "--resume: {} line {}: `{c}` is not a cost",
                        path.display(),
                        line + 2
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        rows.push((values, per_run));
    }
    Ok(rows)
}

pub fn tune(a: TuneArgs) -> Result<(), CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let params: Vec<Param> =
        a.params.iter().map(|p| Param::parse(p)).collect::<Result<_, _>>().map_err(bad)?;
    if params.is_empty() {
        return Err(bad("expected at least one --param KEY=RANGE".into()));
    }
    if a.trials == 0
        || a.batch == 0
        || a.startup == 0
        || a.seeds.is_empty()
        || (matches!(a.executor, ExecutorKind::Local) && a.jobs == 0)
    {
        return Err(bad(
            "--trials, --batch, --startup, --jobs and --seeds need at least one".into()
        ));
    }
    let cpus_per_run = a.ray_cpus_per_run;
    if matches!(a.executor, ExecutorKind::Ray) && !(cpus_per_run > 0.0 && cpus_per_run.is_finite())
    {
        return Err(bad(format!("--ray-cpus-per-run {cpus_per_run}: expected a positive number")));
    }
    let weights = parse_weights(&a.weights).map_err(bad)?;
    // Absolute paths: a Ray worker runs from the same folder, but the names must not depend on it.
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
    std::fs::create_dir_all(&a.out)
        .map_err(|e| bad(format!("--out {}: cannot create the folder ({e})", a.out.display())))?;
    let record = sweep_record(&a, &files);
    let header = csv_header(&params, &files, &a.seeds);
    let mut resumed = if a.resume {
        recorded(&a.out, &record, &header, params.len())?.into_iter()
    } else {
        Vec::new().into_iter()
    };
    std::fs::write(
        a.out.join("sweep.json"),
        serde_json::to_string_pretty(&record).expect("JSON") + "\n",
    )
    .context("writing sweep.json")?;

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
            Executor::ray(&a.ray_python, &a.ray_address, cpus_per_run, &exe, &log)?
        }
    };
    let mut sweep =
        Sweep { files: &files, config: &config, base: &a.set, weights: &weights, executor, bar };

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
                    resumed = Vec::new().into_iter();
                    todo.push(k);
                }
                None => todo.push(k),
            }
        }
        let settings: Vec<Vec<String>> =
            todo.iter().map(|&k| setting(&params, &round[k])).collect();
        for (&k, per_run) in todo.iter().zip(sweep.evaluate(&settings, &a.seeds)?) {
            round[k].per_run = per_run.unwrap_or_default();
        }
        for t in &round {
            if let Some(u) = &t.u {
                optimizer.tell(u, t.cost());
            }
        }
        trials.extend(round);
        write_csv(&a.out.join("trials.csv"), &header, &trials)?;
    }
    if reused > 0 {
        sweep.bar.suspend(|| {
            eprintln!("resumed: {reused} of {} trials were already in trials.csv", trials.len())
        });
    }

    let best = trials
        .iter()
        .enumerate()
        .filter(|(_, t)| t.cost().is_finite())
        .min_by(|x, y| x.1.cost().total_cmp(&y.1.cost()))
        .map(|(i, _)| i);
    let Some(best_i) = best else {
        return Err(CliError::Failed(anyhow!("every trial failed; see the messages above")));
    };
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
    std::fs::write(
        a.out.join("best.toml"),
        header + &toml::to_string(&overlay).context("serialising the overlay")?,
    )
    .context("writing best.toml")?;
    let curves: Vec<(Option<Vec<f64>>, f64)> =
        trials.iter().map(|t| (t.u.is_some().then(|| t.values.clone()), t.cost())).collect();
    let plotted = plots::write(&a.out, &params, &curves).map_err(CliError::Failed)?;

    let mut summary = json!({
        "optimizer": a.optimizer.name(),
        "trials": a.trials,
        "runs": (trials.len() - reused) as u64 * runs_per_setting,
        "baseline_cost": Some(trials[0].cost()).filter(|c| c.is_finite()),
        "best_trial": best_i,
        "best_cost": best_cost,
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
    println!("{}", serde_json::to_string_pretty(&summary).context("serialising the summary")?);
    if best_i == 0 {
        // A result, not an error: the scenarios' values are the best found.
        eprintln!("no trial beat the scenarios' own values; best.toml is empty");
    }
    Ok(())
}

/// A trial's `--set` overrides (none for the baseline).
fn setting(params: &[Param], t: &Trial) -> Vec<String> {
    if t.u.is_none() {
        Vec::new()
    } else {
        params.iter().zip(&t.values).map(|(p, v)| p.setting(*v)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_and_map_onto_their_scale() {
        let p = Param::parse("tracker.r=log:0.01..1").unwrap();
        assert!((p.at(0.5) - 0.1).abs() < 1e-12);
        let i = Param::parse("tracker.max_failures=int:10..20").unwrap();
        assert_eq!((i.at(0.0), i.at(0.9999)), (10.0, 20.0));
        assert!(
            Param::parse("tracker.r=1..0").is_err()
                && Param::parse("tracker.r=log:0..1").is_err()
                && Param::parse("tracker.r").is_err()
        );
        let e = Param::parse("tracker.max_failures=int:1.5..3").unwrap_err();
        assert!(e.contains("whole-number"), "{e}");
        assert!(Param::parse("tracker..r=0..1").is_err());
    }
}
