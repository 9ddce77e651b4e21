//! The ground-truth ("oracle") detector: the drone's true projected box, with seeded pixel
//! noise, misses and false positives, behind the tracker's detector interface; the confidence
//! gate applies to it as to the learned detector. Besides random errors it has the learned
//! detector's real failures, so the suite tests the tracker against them without the model:
//! false boxes anchored on scene things (named geoms, or static clutter of a drone's size drawn
//! by the seed), boxed in every image they show in at a high confidence; misses that grow with
//! the drone's range; box noise and looseness that grow with it.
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
    /// The drone's miss probability by its range, `[[range_m, probability], ...]` by rising
    /// range, linear between and flat beyond (default none); it adds to `miss_probability`.
    /// scenes/overlays/learned_failures.toml has the shipped model's, from `eval-detector`.
    pub miss_by_range: Vec<[f64; 2]>,
    /// Each box edge's 1σ grows by this per metre of the drone's range, px/m (default 0).
    pub pixel_noise_per_m: f64,
    /// Each edge of the drone's box lies out by this per metre of range, px/m (default 0): far
    /// boxes are loose.
    pub loosen_per_m_px: f64,
    /// Scene geoms boxed as a drone in every image they show in, by name (default none).
    pub false_positive_geoms: Vec<String>,
    /// Static things of a drone's size (0.08 to 0.35 m bounding radius) drawn from the scene
    /// by the seed and boxed likewise (default 0).
    pub false_positive_clutter: usize,
    /// The confidence of those anchored boxes (default 0.998: the learned detector's on a stack
    /// of boxes in a scene it was not trained in, above the drone's).
    pub anchored_confidence: f64,
}

impl Default for OracleSpec {
    fn default() -> Self {
        OracleSpec {
            pixel_noise_px: 0.0,
            miss_probability: 0.0,
            false_positives_per_image: 0.0,
            confidence: 0.97,
            min_size_px: 3.0,
            miss_by_range: Vec::new(),
            pixel_noise_per_m: 0.0,
            loosen_per_m_px: 0.0,
            false_positive_geoms: Vec::new(),
            false_positive_clutter: 0,
            anchored_confidence: 0.998,
        }
    }
}

impl OracleSpec {
    /// The miss probability of a drone `range_m` away.
    fn miss_at(&self, range_m: f64) -> f64 {
        let by_range = match self.miss_by_range.as_slice() {
            [] => 0.0,
            t => {
                let i = t.partition_point(|[r, _]| *r <= range_m);
                match (i.checked_sub(1).map(|j| t[j]), t.get(i)) {
                    (None, Some(&[_, p])) | (Some([_, p]), None) => p,
                    (Some([r0, p0]), Some(&[r1, p1])) => {
                        p0 + (p1 - p0) * (range_m - r0) / (r1 - r0)
                    }
                    (None, None) => 0.0,
                }
            }
        };
        1.0 - (1.0 - self.miss_probability) * (1.0 - by_range)
    }

    /// The first value out of range, as (key within `[detector]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let t = &self.miss_by_range;
        if t.iter().any(|[r, p]| !(r.is_finite() && *r >= 0.0 && (0.0..=1.0).contains(p)))
            || t.windows(2).any(|w| w[1][0] <= w[0][0])
        {
            return Err((
                "oracle.miss_by_range",
                format!(
                    "expected [range_m, probability] pairs by rising range (≥ 0 m, 0 to 1), found {t:?}"
                ),
            ));
        }
        for (v, key) in [
            (self.pixel_noise_per_m, "oracle.pixel_noise_per_m"),
            (self.loosen_per_m_px, "oracle.loosen_per_m_px"),
        ] {
            if !(v.is_finite() && (0.0..=50.0).contains(&v)) {
                return Err((key, format!("expected 0 to 50 px/m, found {v}")));
            }
        }
        if self.false_positive_clutter > 50 {
            return Err((
                "oracle.false_positive_clutter",
                format!("expected 0 to 50 things, found {}", self.false_positive_clutter),
            ));
        }
        if !(0.0..=1.0).contains(&self.anchored_confidence) {
            return Err((
                "oracle.anchored_confidence",
                format!("expected a confidence in [0, 1], found {}", self.anchored_confidence),
            ));
        }
        Ok(())
    }
}

/// What the oracle is told of an image: the drone's true box and its range, when it is in
/// front of the camera, and the boxes of the scene things it mistakes for a drone that show.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OracleTruth {
    pub drone: Option<(BBox, f64)>,
    pub anchors: Vec<BBox>,
}

pub struct OracleDetector {
    spec: OracleSpec,
    rng: ChaCha8Rng,
    /// The truth of the image about to be detected (set by the loop from the simulator).
    pub truth: OracleTruth,
}

impl OracleDetector {
    pub fn new(spec: OracleSpec, seed: u64) -> Self {
        OracleDetector { spec, rng: ChaCha8Rng::seed_from_u64(seed), truth: OracleTruth::default() }
    }
}

impl Detector for OracleDetector {
    fn detect(&mut self, image: &ColorImage) -> Vec<Detection> {
        let s = &self.spec;
        let mut out = Vec::new();
        let (w, h) = (image.width as f64, image.height as f64);
        let range = self.truth.drone.map_or(0.0, |(_, r)| r);
        let miss = self.rng.random::<f64>() < s.miss_at(range);
        if let Some((b, _)) = self
            .truth
            .drone
            .filter(|(b, _)| b.width() >= s.min_size_px && b.height() >= s.min_size_px && !miss)
        {
            let sigma = s.pixel_noise_px + s.pixel_noise_per_m * range;
            let mut e = || sigma * Distribution::<f64>::sample(&StandardNormal, &mut self.rng);
            let out_by = s.loosen_per_m_px * range;
            let (u0, v0, u1, v1) = (
                b.u0 + e() - out_by,
                b.v0 + e() - out_by,
                b.u1 + e() + out_by,
                b.v1 + e() + out_by,
            );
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
        for b in &self.truth.anchors {
            let mut e =
                || s.pixel_noise_px * Distribution::<f64>::sample(&StandardNormal, &mut self.rng);
            let (u0, v0, u1, v1) = (b.u0 + e(), b.v0 + e(), b.u1 + e(), b.v1 + e());
            out.push(Detection {
                class: Class::Uav,
                confidence: s.anchored_confidence,
                bbox: BBox { u0: u0.min(u1), v0: v0.min(v1), u1: u0.max(u1), v1: v0.max(v1) },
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
            d.truth.drone = Some((truth, 3.0));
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
        exact.truth.drone = Some((truth, 3.0));
        assert_eq!(exact.detect(&img)[0].bbox, truth);
        exact.truth.drone = Some((BBox { u0: 10.0, v0: 10.0, u1: 12.0, v1: 20.0 }, 3.0));
        assert!(exact.detect(&img).is_empty(), "too small to detect");
    }

    #[test]
    fn misses_grow_with_range_and_anchored_things_are_boxed_every_time() {
        let img = ColorImage { stamp_s: 0.0, width: 640, height: 480, rgb: vec![] };
        let truth = BBox { u0: 300.0, v0: 200.0, u1: 340.0, v1: 215.0 };
        let thing = BBox { u0: 100.0, v0: 300.0, u1: 130.0, v1: 330.0 };
        let spec = OracleSpec {
            miss_by_range: vec![[5.0, 0.0], [10.0, 0.4]],
            loosen_per_m_px: 1.0,
            ..Default::default()
        };
        assert_eq!(spec.miss_at(2.0), 0.0);
        assert!((spec.miss_at(7.5) - 0.2).abs() < 1e-12 && spec.miss_at(20.0) == 0.4);
        let mut d = OracleDetector::new(spec, 5);
        let mut hits = |range: f64| {
            d.truth = OracleTruth { drone: Some((truth, range)), anchors: vec![thing] };
            let ds: Vec<Vec<Detection>> = (0..2000).map(|_| d.detect(&img)).collect();
            assert!(ds.iter().all(|b| b.iter().any(|x| x.bbox == thing && x.confidence == 0.998)));
            let drone: Vec<&Detection> =
                ds.iter().flatten().filter(|x| x.confidence == 0.97).collect();
            assert!(drone.iter().all(|x| x.bbox.u0 == 300.0 - range), "loosened by 1 px/m");
            drone.len() as f64 / 2000.0
        };
        assert_eq!(hits(3.0), 1.0);
        assert!((hits(7.5) - 0.8).abs() < 0.03);
        assert!((hits(12.0) - 0.6).abs() < 0.03);
        let bad = OracleSpec { miss_by_range: vec![[5.0, 0.1], [4.0, 0.2]], ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "oracle.miss_by_range");
    }
}
