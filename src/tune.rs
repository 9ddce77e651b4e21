//! `tandem tune`: search scenario keys (the Kalman Q/R, the PID gains, any `--set` key) for the
//! lowest weighted cost over several scenarios and seeds. The search is a Latin hypercube: each
//! parameter's range is cut into `trials` equal strata (in log space for `log:` ranges) and every
//! stratum is sampled once, in a seeded random pairing, so few trials still cover each range. Trial
//! 0 is the scenarios' own values. Every trial goes to trials.csv; the best becomes an overlay TOML
//! that `tandem run --config` applies; baseline and best are then scored on held-out seeds.
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::json;
use sim::scenario::Scenario;

use crate::CliError;

#[derive(Clone, Debug)]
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
        let (key, range) = s.split_once('=').ok_or_else(|| format!("--param `{s}`: expected KEY=LO..HI, KEY=log:LO..HI or KEY=int:LO..HI"))?;
        let (scale, range) = match range.split_once(':') {
            Some(("log", r)) => (Scale::Log, r),
            Some(("int", r)) => (Scale::Integer, r),
            Some((other, _)) => return Err(format!("--param `{s}`: unknown scale `{other}` (expected log: or int:)")),
            None => (Scale::Linear, range),
        };
        let (lo, hi) = range.split_once("..").ok_or_else(|| format!("--param `{s}`: expected a range LO..HI"))?;
        let num = |v: &str| v.trim().parse::<f64>().map_err(|_| format!("--param `{s}`: `{v}` is not a number"));
        let (lo, hi) = (num(lo)?, num(hi)?);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!("--param `{s}`: expected LO < HI"));
        }
        if matches!(scale, Scale::Log) && lo <= 0.0 {
            return Err(format!("--param `{s}`: a log range needs LO > 0"));
        }
        if matches!(scale, Scale::Integer) && (lo.fract() != 0.0 || hi.fract() != 0.0) {
            return Err(format!("--param `{s}`: an int range needs whole-number bounds, e.g. int:2..5"));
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

pub struct TuneArgs {
    pub scenarios: Vec<String>,
    pub params: Vec<String>,
    pub trials: usize,
    pub jobs: usize,
    pub seeds: Vec<u64>,
    pub holdout_seeds: Vec<u64>,
    pub weights: Vec<String>,
    pub set: Vec<String>,
    pub seed: u64,
    pub out: PathBuf,
}

/// Latin-hypercube samples: `n` rows of one value per parameter.
fn latin_hypercube(params: &[Param], n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let columns: Vec<Vec<f64>> = params
        .iter()
        .map(|p| {
            let mut strata: Vec<usize> = (0..n).collect();
            strata.shuffle(&mut rng);
            strata.into_iter().map(|k| p.at((k as f64 + rng.random::<f64>()) / n as f64)).collect()
        })
        .collect();
    (0..n).map(|i| columns.iter().map(|c| c[i]).collect()).collect()
}

fn parse_weights(ws: &[String]) -> Result<Vec<(String, f64)>, String> {
    if ws.is_empty() {
        return Ok(vec![("tracker.rmse_3d_m".into(), 1.0)]);
    }
    ws.iter()
        .map(|w| {
            let (k, v) = w.split_once('=').ok_or_else(|| format!("--weight `{w}`: expected SCORE_KEY=WEIGHT"))?;
            let v: f64 = v.trim().parse().map_err(|_| format!("--weight `{w}`: `{v}` is not a number"))?;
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
        let matched: Vec<PathBuf> = glob::glob(g).map_err(|e| format!("--scenarios `{g}`: {e}"))?.filter_map(Result::ok).filter(|p| p.is_file()).collect();
        if matched.is_empty() {
            return Err(format!("--scenarios `{g}`: no scenario file matches"));
        }
        files.extend(matched);
    }
    files.sort();
    files.dedup();
    Ok(files)
}

/// One run's weighted cost terms; a weighted key a scenario's score lacks contributes nothing.
/// The run is `tandem score` in a process of its own: one that crashes (lavapipe has faulted in its
/// JIT-compiled code with two renderers in one process) fails its trial, not the whole search.
fn run_cost(file: &Path, sets: &[String], weights: &[(String, f64)]) -> Result<(f64, usize), CliError> {
    let exe = std::env::current_exe().context("finding the tandem executable")?;
    let out = std::process::Command::new(exe).arg("score").arg("--no-expect").arg(file).args(sets.iter().flat_map(|s| ["--set", s])).output().context("starting a run")?;
    if !out.status.success() {
        let what = format!("{} {}", file.display(), sets.join(" "));
        let err = String::from_utf8_lossy(&out.stderr);
        let err = err.trim().trim_start_matches("error: ");
        return Err(match out.status.code() {
            Some(2) => CliError::BadInput(anyhow!("{what}: {err}")),
            _ => CliError::Failed(anyhow!("{what}: {} {err}", out.status)),
        });
    }
    let score: serde_json::Value = serde_json::from_slice(&out.stdout).with_context(|| format!("reading the score of {}", file.display()))?;
    let mut cost = 0.0;
    let mut found = 0;
    for (k, w) in weights {
        match k.split('.').try_fold(&score, |v, part| v.get(part)) {
            Some(v) if v.is_null() => {
                // The run could not give it (no estimate at all): the worst cost there is.
                cost = f64::INFINITY;
                found += 1;
            }
            Some(v) => {
                if let Some(v) = v.as_f64() {
                    cost += w * v;
                    found += 1;
                }
            }
            None => {}
        }
    }
    Ok((cost, found))
}

struct Evaluation {
    cost: f64,
    per_run: Vec<f64>,
}

/// Mean cost of one setting over every scenario × seed.
fn evaluate(files: &[PathBuf], seeds: &[u64], base: &[String], setting: &[String], weights: &[(String, f64)], bar: &ProgressBar) -> Result<Evaluation, CliError> {
    let mut per_run = Vec::new();
    for f in files {
        let mut found_any = false;
        for s in seeds {
            let mut sets = base.to_vec();
            sets.extend(setting.iter().cloned());
            sets.push(format!("seed={s}"));
            let (c, found) = run_cost(f, &sets, weights)?;
            found_any |= found > 0;
            per_run.push(c);
            bar.inc(1);
        }
        if !found_any {
            return Err(CliError::BadInput(anyhow!("{}: its score has none of the weighted keys ({})", f.display(), weights.iter().map(|w| w.0.as_str()).collect::<Vec<_>>().join(", "))));
        }
    }
    Ok(Evaluation { cost: per_run.iter().sum::<f64>() / per_run.len() as f64, per_run })
}

pub fn tune(a: TuneArgs) -> Result<(), CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let params: Vec<Param> = a.params.iter().map(|p| Param::parse(p)).collect::<Result<_, _>>().map_err(bad)?;
    if params.is_empty() {
        return Err(bad("expected at least one --param KEY=RANGE".into()));
    }
    if a.trials == 0 || a.jobs == 0 || a.seeds.is_empty() {
        return Err(bad("--trials, --jobs and --seeds need at least one".into()));
    }
    let weights = parse_weights(&a.weights).map_err(bad)?;
    let files = expand(&a.scenarios).map_err(bad)?;
    // Every sampled value must load: check the range ends on every scenario before spending time.
    for f in &files {
        for p in &params {
            for v in [p.lo, p.hi] {
                let mut sets = a.set.clone();
                sets.push(p.setting(v));
                Scenario::load(f, &sets).map_err(|e| bad(format!("--param {}: {e}", p.key)))?;
            }
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    let samples = latin_hypercube(&params, a.trials, a.seed);
    let settings: Vec<Vec<String>> = std::iter::once(Vec::new()).chain(samples.iter().map(|row| params.iter().zip(row).map(|(p, v)| p.setting(*v)).collect())).collect();
    let runs_per_setting = (files.len() * a.seeds.len()) as u64;
    let holdout_runs = if a.holdout_seeds.is_empty() { 0 } else { 2 * (files.len() * a.holdout_seeds.len()) as u64 };
    let bar = ProgressBar::new(settings.len() as u64 * runs_per_setting + holdout_runs);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed_precise} (eta {eta})").expect("a valid template"));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.jobs).build().context("starting the worker threads")?;
    let results: Vec<Result<Evaluation, CliError>> = pool.install(|| settings.par_iter().map(|s| evaluate(&files, &a.seeds, &a.set, s, &weights, &bar)).collect());

    // trials.csv, in trial order whatever the threads did.
    let mut csv = String::from("trial");
    for p in &params {
        csv += &format!(",{}", p.key);
    }
    csv += ",cost";
    for f in &files {
        for s in &a.seeds {
            csv += &format!(",{}@seed{s}", f.file_stem().map_or(String::new(), |n| n.to_string_lossy().into_owned()));
        }
    }
    csv += "\n";
    let mut best: Option<(usize, f64)> = None;
    for (i, r) in results.iter().enumerate() {
        let values: Vec<String> = if i == 0 { params.iter().map(|_| "scenario".to_string()).collect() } else { samples[i - 1].iter().map(|v| format!("{v}")).collect() };
        let (cost, per_run) = match r {
            Ok(e) => (e.cost, e.per_run.iter().map(|c| format!("{c}")).collect::<Vec<_>>()),
            Err(CliError::BadInput(e)) => return Err(CliError::BadInput(anyhow!("trial {i}: {e:#}"))),
            Err(CliError::Failed(e)) => {
                bar.println(format!("trial {i} failed: {e:#}"));
                (f64::INFINITY, vec![])
            }
        };
        csv += &format!("{}{},{},{cost}{}\n", if i == 0 { "baseline" } else { "" }, if i == 0 { String::new() } else { i.to_string() }, values.join(","), per_run.iter().map(|c| format!(",{c}")).collect::<String>());
        if cost.is_finite() && best.is_none_or(|(_, b)| cost < b) {
            best = Some((i, cost));
        }
    }
    std::fs::write(a.out.join("trials.csv"), csv).context("writing trials.csv")?;
    let Some((best_i, best_cost)) = best else {
        return Err(CliError::Failed(anyhow!("every trial failed; see the messages above")));
    };

    // The overlay: the best setting as nested TOML tables.
    let mut overlay = toml::Table::new();
    if best_i > 0 {
        for (p, v) in params.iter().zip(&samples[best_i - 1]) {
            let value = match p.scale {
                Scale::Integer => toml::Value::Integer(*v as i64),
                _ => toml::Value::Float(*v),
            };
            sim::scenario::set_path(&mut overlay, &p.path, value).map_err(|e| bad(format!("--param {}: {e}", p.key)))?;
        }
    }
    let header = format!(
        "# tandem tune: trial {best_i} of {} ({}), cost {best_cost:.6} on seeds {:?} of {}.\n# Apply it with: tandem run SCENARIO --config {}\n",
        a.trials,
        if best_i == 0 { "the scenarios' own values: no sample beat them" } else { "Latin hypercube" },
        a.seeds,
        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
        a.out.join("best.toml").display()
    );
    std::fs::write(a.out.join("best.toml"), header + &toml::to_string(&overlay).context("serialising the overlay")?).context("writing best.toml")?;

    let mut summary = json!({
        "trials": a.trials,
        "runs": settings.len() as u64 * runs_per_setting,
        "baseline_cost": results[0].as_ref().ok().map(|e| e.cost),
        "best_trial": best_i,
        "best_cost": best_cost,
        "best": overlay,
        "trials_csv": a.out.join("trials.csv").display().to_string(),
        "overlay": a.out.join("best.toml").display().to_string(),
    });
    if !a.holdout_seeds.is_empty() {
        let (baseline, tuned) = pool.install(|| rayon::join(|| evaluate(&files, &a.holdout_seeds, &a.set, &[], &weights, &bar), || evaluate(&files, &a.holdout_seeds, &a.set, &settings[best_i], &weights, &bar)));
        summary["holdout_seeds"] = json!(a.holdout_seeds);
        summary["holdout_baseline_cost"] = json!(baseline?.cost);
        summary["holdout_best_cost"] = json!(tuned?.cost);
    }
    bar.finish_and_clear();
    println!("{}", serde_json::to_string_pretty(&summary).context("serialising the summary")?);
    if best_i == 0 {
        // A result, not an error: the scenarios' values are the best found.
        eprintln!("no trial beat the scenarios' own values; best.toml is empty");
    }
    Ok(())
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
        assert!(Param::parse("tracker.r=1..0").is_err() && Param::parse("tracker.r=log:0..1").is_err() && Param::parse("tracker.r").is_err());
        let e = Param::parse("tracker.max_failures=int:1.5..3").unwrap_err();
        assert!(e.contains("whole-number"), "{e}");
        assert!(Param::parse("tracker..r=0..1").is_err());
    }

    #[test]
    fn latin_hypercube_fills_every_stratum_once() {
        let params = [Param::parse("a=0..1").unwrap(), Param::parse("b=log:1..100").unwrap()];
        let rows = latin_hypercube(&params, 10, 3);
        let mut strata: Vec<usize> = rows.iter().map(|r| (r[0] * 10.0) as usize).collect();
        strata.sort();
        assert_eq!(strata, (0..10).collect::<Vec<_>>());
        assert_eq!(rows, latin_hypercube(&params, 10, 3), "seeded");
        assert_ne!(rows, latin_hypercube(&params, 10, 4));
    }
}
