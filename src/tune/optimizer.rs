//! The search's proposals, in the unit cube (one coordinate in [0, 1) per parameter; `Param::at`
//! maps it onto the parameter's linear, log or integer range). The Latin hypercube cuts each
//! coordinate into `trials` equal strata and samples every stratum once in a seeded random pairing.
//! TPE (the `tpe` crate, a Tree-structured Parzen Estimator per coordinate, as Optuna's default
//! sampler) starts from a Latin hypercube of `startup` trials and then proposes where the best
//! tenth of the trials so far is dense and the rest is not. Proposals come in rounds and the
//! optimizer learns only from whole rounds, so the trials depend on the seed and the round size,
//! never on how many runs went in parallel or where.
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// Latin hypercube: stratified random search.
    Lhs,
    /// Tree-structured Parzen Estimator after a Latin-hypercube start.
    Tpe,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Lhs => "lhs",
            Kind::Tpe => "tpe",
        }
    }
}

pub struct Optimizer {
    /// The Latin-hypercube rows handed out first (all of them for `Lhs`).
    startup: Vec<Vec<f64>>,
    asked: usize,
    tpe: Option<(Vec<tpe::TpeOptimizer>, ChaCha8Rng)>,
}

/// `n` Latin-hypercube rows of `dims` unit coordinates.
pub fn latin_hypercube(dims: usize, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let columns: Vec<Vec<f64>> = (0..dims)
        .map(|_| {
            let mut strata: Vec<usize> = (0..n).collect();
            strata.shuffle(&mut rng);
            strata.into_iter().map(|k| (k as f64 + rng.random::<f64>()) / n as f64).collect()
        })
        .collect();
    (0..n).map(|i| columns.iter().map(|c| c[i]).collect()).collect()
}

impl Optimizer {
    pub fn new(kind: Kind, dims: usize, trials: usize, startup: usize, seed: u64) -> Optimizer {
        match kind {
            Kind::Lhs => {
                Optimizer { startup: latin_hypercube(dims, trials, seed), asked: 0, tpe: None }
            }
            Kind::Tpe => {
                let unit = || {
                    tpe::TpeOptimizer::new(
                        tpe::parzen_estimator(),
                        tpe::range(0.0, 1.0).expect("0 < 1"),
                    )
                };
                let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7e5e_ed00);
                Optimizer {
                    startup: latin_hypercube(dims, startup.min(trials).max(1), seed),
                    asked: 0,
                    tpe: Some(((0..dims).map(|_| unit()).collect(), rng)),
                }
            }
        }
    }

    /// The next `n` proposals, from what `tell` has taught so far.
    pub fn ask(&mut self, n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| {
                let row = match (self.startup.get(self.asked), &mut self.tpe) {
                    (Some(row), _) => row.clone(),
                    (None, Some((dims, rng))) => dims
                        .iter_mut()
                        .map(|d| d.ask(rng).expect("a Parzen estimator always samples"))
                        .collect(),
                    (None, None) => {
                        unreachable!("a Latin hypercube is asked for no more than its trials")
                    }
                };
                self.asked += 1;
                row
            })
            .collect()
    }

    /// A proposal's cost (infinite for a failed trial: the worst there is).
    pub fn tell(&mut self, u: &[f64], cost: f64) {
        if let Some((dims, _)) = &mut self.tpe {
            for (d, &x) in dims.iter_mut().zip(u) {
                d.tell(x, cost).expect("proposals lie in the unit range and costs are never NaN");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin_hypercube_fills_every_stratum_once() {
        let rows = latin_hypercube(2, 10, 3);
        for d in 0..2 {
            let mut strata: Vec<usize> = rows.iter().map(|r| (r[d] * 10.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(rows, latin_hypercube(2, 10, 3), "seeded");
        assert_ne!(rows, latin_hypercube(2, 10, 4));
    }

    /// On a smooth bowl TPE ends nearer the minimum than the Latin hypercube at equal trials, over
    /// several seeds, and is as reproducible.
    #[test]
    fn tpe_learns_from_its_rounds_and_is_seeded() {
        let bowl = |u: &[f64]| u.iter().map(|x| (x - 0.3).powi(2)).sum::<f64>();
        let best = |kind, seed| {
            let mut opt = Optimizer::new(kind, 3, 60, 10, seed);
            let mut best = f64::INFINITY;
            for _ in 0..15 {
                for u in opt.ask(4) {
                    let c = bowl(&u);
                    best = best.min(c);
                    opt.tell(&u, c);
                }
            }
            best
        };
        let (mut tpe, mut lhs) = (0.0, 0.0);
        for seed in 1..=5 {
            tpe += best(Kind::Tpe, seed);
            lhs += best(Kind::Lhs, seed);
        }
        assert!(tpe < lhs, "mean best: TPE {tpe} vs LHS {lhs}");
        assert_eq!(best(Kind::Tpe, 2), best(Kind::Tpe, 2));
        // A failed trial's infinite cost is taken as the worst, not an error.
        let mut opt = Optimizer::new(Kind::Tpe, 1, 5, 1, 1);
        let u = opt.ask(1).remove(0);
        opt.tell(&u, f64::INFINITY);
        assert!(opt.ask(2).iter().all(|r| (0.0..1.0).contains(&r[0])));
    }
}
