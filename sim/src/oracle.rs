//! The ground-truth ("oracle") detector: the drone's true projected box, with seeded pixel
//! noise, misses and false positives, behind the tracker's detector interface. The learned
//! detector replaces it later; the confidence gate applies to both.
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tracker::detect::{BBox, Class, Detection, Detector};
use tracker::sensors::ColorImage;

/// The oracle's errors: the scenario's `[detector.oracle]` table (defaults: a perfect detector).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OracleSpec {
    /// 1σ of each box edge, pixels (default 0).
    pub pixel_noise_px: f64,
    /// Probability of missing a visible drone (default 0).
    pub miss_probability: f64,
    /// Mean number of spurious boxes per image, Poisson (default 0).
    pub false_positives_per_image: f64,
    /// Confidence of true detections (default 0.97); spurious ones draw theirs uniformly in [0.5, 1].
    pub confidence: f64,
    /// Boxes smaller than this (pixels, either side) are not detected (default 3).
    pub min_size_px: f64,
}

impl Default for OracleSpec {
    fn default() -> Self {
        OracleSpec {
            pixel_noise_px: 0.0,
            miss_probability: 0.0,
            false_positives_per_image: 0.0,
            confidence: 0.97,
            min_size_px: 3.0,
        }
    }
}

pub struct OracleDetector {
    spec: OracleSpec,
    rng: ChaCha8Rng,
    /// The true box of the image about to be detected (set by the loop from the simulator).
    pub truth: Option<BBox>,
}

impl OracleDetector {
    pub fn new(spec: OracleSpec, seed: u64) -> Self {
        OracleDetector { spec, rng: ChaCha8Rng::seed_from_u64(seed), truth: None }
    }
}

impl Detector for OracleDetector {
    fn detect(&mut self, image: &ColorImage) -> Vec<Detection> {
        let s = &self.spec;
        let mut out = Vec::new();
        let (w, h) = (image.width as f64, image.height as f64);
        let miss = self.rng.random::<f64>() < s.miss_probability;
        if let Some(b) = self
            .truth
            .filter(|b| b.width() >= s.min_size_px && b.height() >= s.min_size_px && !miss)
        {
            let mut e =
                || s.pixel_noise_px * Distribution::<f64>::sample(&StandardNormal, &mut self.rng);
            let (u0, v0, u1, v1) = (b.u0 + e(), b.v0 + e(), b.u1 + e(), b.v1 + e());
            out.push(Detection {
                class: Class::Uav,
                confidence: s.confidence,
                bbox: BBox { u0: u0.min(u1), v0: v0.min(v1), u1: u0.max(u1), v1: v0.max(v1) },
            });
        }
        // Poisson count of false positives by inversion.
        let (mut k, mut p, limit) = (0, 1.0, (-s.false_positives_per_image).exp());
        loop {
            p *= self.rng.random::<f64>();
            if p <= limit {
                break;
            }
            k += 1;
        }
        for _ in 0..k {
            let (cw, ch) = (self.rng.random_range(8.0..80.0), self.rng.random_range(6.0..40.0));
            let (u, v) = (self.rng.random_range(0.0..w - cw), self.rng.random_range(0.0..h - ch));
            out.push(Detection {
                class: Class::Uav,
                confidence: self.rng.random_range(0.5..1.0),
                bbox: BBox { u0: u, v0: v, u1: u + cw, v1: v + ch },
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_misses_and_false_positives_are_seeded() {
        let img = ColorImage { stamp_s: 0.0, width: 640, height: 480, rgb: vec![] };
        let truth = BBox { u0: 300.0, v0: 200.0, u1: 340.0, v1: 215.0 };
        let spec = OracleSpec {
            pixel_noise_px: 2.0,
            miss_probability: 0.2,
            false_positives_per_image: 0.5,
            ..Default::default()
        };
        let run = |seed| {
            let mut d = OracleDetector::new(spec.clone(), seed);
            d.truth = Some(truth);
            (0..2000).map(|_| d.detect(&img)).collect::<Vec<_>>()
        };
        let (a, b) = (run(1), run(1));
        assert_eq!(a, b);
        let hits = a.iter().filter(|ds| ds.iter().any(|d| d.bbox.iou(&truth) > 0.5)).count() as f64
            / 2000.0;
        let spurious = a
            .iter()
            .map(|ds| ds.iter().filter(|d| d.bbox.iou(&truth) < 0.1).count())
            .sum::<usize>() as f64
            / 2000.0;
        assert!((hits - 0.8).abs() < 0.03, "hit rate {hits}");
        assert!((spurious - 0.5).abs() < 0.06, "false positives per image {spurious}");
        let mut exact = OracleDetector::new(OracleSpec::default(), 3);
        exact.truth = Some(truth);
        assert_eq!(exact.detect(&img)[0].bbox, truth);
        exact.truth = Some(BBox { u0: 10.0, v0: 10.0, u1: 12.0, v1: 20.0 });
        assert!(exact.detect(&img).is_empty(), "too small to detect");
    }
}
