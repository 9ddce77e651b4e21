//! The trials of a sweep: each one's cost from its runs, the runs dispatched through the
//! executor, and trials.csv written after each round and read back by `--resume`.
use std::path::{Path, PathBuf};

use anyhow::anyhow;
use indicatif::ProgressBar;

use super::executor::{Executor, Job, RunError};
use super::param::Param;
use crate::CliError;

/// One trial: its unit-cube point (none for the baseline), its values and its cost per run.
pub(super) struct Trial {
    pub(super) u: Option<Vec<f64>>,
    pub(super) values: Vec<f64>,
    /// Scenario × seed, in the CSV's column order; empty when the trial failed.
    pub(super) per_run: Vec<f64>,
}

impl Trial {
    /// Its values as trials.csv writes them (the baseline's as `scenario`), which a resumed
    /// sweep compares with what the optimizer asks again.
    pub(super) fn written(&self) -> Vec<String> {
        if self.u.is_none() {
            vec!["scenario".into(); self.values.len()]
        } else {
            self.values.iter().map(|v| format!("{v}")).collect()
        }
    }

    pub(super) fn cost(&self) -> f64 {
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

pub(super) struct Sweep<'a> {
    pub(super) files: &'a [PathBuf],
    pub(super) config: &'a [PathBuf],
    pub(super) base: &'a [String],
    pub(super) weights: &'a [(String, f64)],
    pub(super) executor: Executor,
    pub(super) bar: ProgressBar,
}

impl Sweep<'_> {
    /// Each setting's cost per scenario × seed; `None` for a setting with a failed run (the reason
    /// printed). A run with bad input stops the sweep.
    pub(super) fn evaluate(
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
                            self.bar.suspend(|| {
                                crate::console::note!("a run failed, so its trial does: {e}")
                            });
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

pub(super) fn csv_header(params: &[Param], files: &[PathBuf], seeds: &[u64]) -> Vec<String> {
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

pub(super) fn write_csv(path: &Path, header: &[String], trials: &[Trial]) -> Result<(), CliError> {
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
    super::write_whole(path, csv)
}

/// A trial an interrupted sweep recorded: its values as written, its cost per run (empty if it failed).
type Recorded = (Vec<String>, Vec<f64>);

pub(super) fn recorded(
    out: &Path,
    record: &serde_json::Value,
    header: &[String],
    n_params: usize,
) -> Result<Vec<Recorded>, CliError> {
    let bad = |e: String| CliError::BadInput(anyhow!(e));
    let sweep_json = out.join("sweep.json");
    let text = tracker::file::read_text(&sweep_json, "sweep.json", tracker::file::TEXT_LIMIT)
        .map_err(|e| {
            bad(format!(
                "--resume: {} ({e}); is {} a sweep's folder?",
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
    let bytes = tracker::file::read_bounded(&path, "trials.csv", tracker::file::CSV_LIMIT)
        .map_err(|e| bad(format!("--resume: {} ({e})", path.display())))?;
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(bytes.as_slice());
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

/// A trial's `--set` overrides (none for the baseline).
pub(super) fn setting(params: &[Param], t: &Trial) -> Vec<String> {
    if t.u.is_none() {
        Vec::new()
    } else {
        params.iter().zip(&t.values).map(|(p, v)| p.setting(*v)).collect()
    }
}
