//! The detector the loop runs: the ground-truth oracle or the learned model, behind one call.
//! The learned model runs on a thread of its own: an image handed over at a detector tick is
//! processed while the loop renders, casts rays and steps the physics, and its boxes are taken
//! when the modelled latency has passed, in the order the images went in. The loop waits when the
//! boxes are not ready yet, so what it gets never depends on the thread's timing.
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tracker::detect::{Detection, Detector};
use tracker::sensors::ColorImage;
use tracker::yolo::{YoloConfig, YoloDetector};

use crate::oracle::{OracleDetector, OracleSpec, OracleTruth};

#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    serde::Serialize,
    serde::Deserialize,
    PartialEq,
    Eq,
    schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum DetectorKind {
    /// The drone's true projected box, with the errors of `[detector.oracle]`.
    #[default]
    Oracle,
    /// The trained ONNX model (`model`), run through ONNX Runtime as `[detector.learned]` says.
    Learned,
}

/// The 2D detector the loop runs: the scenario's `[detector]` table, its schedule in sim time, and
/// the oracle's error model or the learned model's settings.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorSpec {
    /// `oracle` (default) or `learned`.
    pub kind: DetectorKind,
    /// Detector ticks a second (default 16, the paper's rate on its NUC).
    pub rate_hz: f64,
    /// From the detector's tick to its boxes reaching the tracker, s (default 0.06).
    pub latency_s: f64,
    /// 1σ of the latency from tick to tick, s (default 0; never below zero).
    pub latency_jitter_s: f64,
    /// Boxes at or below this confidence are dropped (default 0.9, the paper; authors' code 0.93).
    pub confidence_gate: f64,
    /// The learned detector's ONNX file, relative to the scenario; required by `kind = "learned"`.
    pub model: Option<String>,
    /// `[detector.oracle]`: the ground-truth detector's errors.
    pub oracle: OracleSpec,
    /// `[detector.learned]`: the learned model's input size, threads, score floor and NMS.
    pub learned: YoloConfig,
}

impl Default for DetectorSpec {
    fn default() -> Self {
        DetectorSpec {
            kind: DetectorKind::Oracle,
            rate_hz: 16.0,
            latency_s: 0.06,
            latency_jitter_s: 0.0,
            confidence_gate: 0.9,
            model: None,
            oracle: OracleSpec::default(),
            learned: YoloConfig::default(),
        }
    }
}

impl DetectorSpec {
    /// The first value out of range, as (key within `[detector]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let check = |ok: bool, key: &'static str, msg: &str| {
            if ok { Ok(()) } else { Err((key, msg.to_string())) }
        };
        let (o, l) = (&self.oracle, &self.learned);
        check(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 90.0,
            "rate_hz",
            "expected a rate above 0 and at most 90 Hz",
        )?;
        check(
            self.latency_s.is_finite() && (0.0..=2.0).contains(&self.latency_s),
            "latency_s",
            "expected 0 to 2 s",
        )?;
        check(
            self.latency_jitter_s.is_finite() && (0.0..=0.5).contains(&self.latency_jitter_s),
            "latency_jitter_s",
            "expected 0 to 0.5 s",
        )?;
        check(
            (0.0..1.0).contains(&self.confidence_gate),
            "confidence_gate",
            "expected a confidence in [0, 1)",
        )?;
        check(
            o.pixel_noise_px.is_finite() && o.pixel_noise_px >= 0.0,
            "oracle.pixel_noise_px",
            "expected a non-negative number",
        )?;
        check(
            (0.0..=1.0).contains(&o.miss_probability),
            "oracle.miss_probability",
            "expected a probability in [0, 1]",
        )?;
        check(
            o.false_positives_per_image.is_finite()
                && (0.0..=20.0).contains(&o.false_positives_per_image),
            "oracle.false_positives_per_image",
            "expected 0 to 20",
        )?;
        check(
            (0.0..=1.0).contains(&o.confidence),
            "oracle.confidence",
            "expected a confidence in [0, 1]",
        )?;
        check(
            o.min_size_px.is_finite() && o.min_size_px >= 0.0,
            "oracle.min_size_px",
            "expected a non-negative size",
        )?;
        o.validate()?;
        check(
            l.input_size >= 32 && l.input_size <= 1280 && l.input_size % 32 == 0,
            "learned.input_size",
            &format!("expected a multiple of 32 from 32 to 1280, found {}", l.input_size),
        )?;
        check((1..=64).contains(&l.threads), "learned.threads", "expected 1 to 64 threads")?;
        check(
            (0.0..1.0).contains(&l.score_floor),
            "learned.score_floor",
            "expected a score in [0, 1)",
        )?;
        check(l.nms_iou > 0.0 && l.nms_iou <= 1.0, "learned.nms_iou", "expected an IoU in (0, 1]")
    }
}

/// The ONNX Runtime library: `ORT_DYLIB_PATH`, else where `make setup` puts it.
pub fn ort_library() -> PathBuf {
    std::env::var_os("ORT_DYLIB_PATH").map_or_else(
        || {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../.deps/onnxruntime/libonnxruntime.so.1.32.0"
            ))
        },
        PathBuf::from,
    )
}

/// The learned detector's thread: images in, their boxes out, first in first out.
struct DetectorThread {
    images: Option<mpsc::Sender<ColorImage>>,
    boxes: mpsc::Receiver<(Vec<Detection>, Duration)>,
    worker: Option<JoinHandle<()>>,
}

impl DetectorThread {
    fn spawn(mut model: impl Detector + Send + 'static) -> std::io::Result<DetectorThread> {
        let (images, inbox) = mpsc::channel::<ColorImage>();
        let (outbox, boxes) = mpsc::channel();
        let worker = std::thread::Builder::new().name("detector".into()).spawn(move || {
            for image in inbox {
                let start = Instant::now();
                let boxes = model.detect(&image);
                if outbox.send((boxes, start.elapsed())).is_err() {
                    break;
                }
            }
        })?;
        Ok(DetectorThread { images: Some(images), boxes, worker: Some(worker) })
    }
}

impl Drop for DetectorThread {
    fn drop(&mut self) {
        self.images = None; // closes the inbox: the worker finishes what it holds and ends
        if let Some(w) = self.worker.take() {
            w.join().ok();
        }
    }
}

pub struct SimDetector {
    kind: Kind,
    /// Oracle boxes not yet taken (the learned ones wait in the thread's outbox).
    ready: VecDeque<Vec<Detection>>,
    /// Wall time the detector spent on the images taken so far (on its thread, for the model).
    pub busy: Duration,
}

enum Kind {
    Oracle(Box<OracleDetector>),
    Learned(DetectorThread),
}

impl SimDetector {
    /// The detector a spec names, seeded; `model` is the learned one's file. A failure is given
    /// as (key within `[detector]`, what went wrong).
    pub fn new(
        d: &DetectorSpec,
        model: Option<&Path>,
        seed: u64,
    ) -> std::result::Result<SimDetector, (&'static str, String)> {
        let kind = match d.kind {
            DetectorKind::Oracle => {
                Kind::Oracle(Box::new(OracleDetector::new(d.oracle.clone(), seed ^ 0x0AC1E)))
            }
            DetectorKind::Learned => {
                let model = model.ok_or(("model", "required by kind = \"learned\"".to_string()))?;
                let yolo = YoloDetector::load(model, &ort_library(), d.learned.clone())
                    .map_err(|msg| ("model", msg))?;
                Kind::Learned(
                    DetectorThread::spawn(yolo).map_err(|e| {
                        ("kind", format!("cannot start the detector's thread: {e}"))
                    })?,
                )
            }
        };
        Ok(SimDetector { kind, ready: VecDeque::new(), busy: Duration::ZERO })
    }

    /// Hands an image over; the oracle is told the truth of it. Its boxes come back from
    /// `take`, in the order the images were submitted.
    pub fn submit(&mut self, image: &ColorImage, truth: &OracleTruth) {
        match &mut self.kind {
            Kind::Oracle(o) => {
                o.truth = truth.clone();
                let start = Instant::now();
                self.ready.push_back(o.detect(image));
                self.busy += start.elapsed();
            }
            Kind::Learned(t) => {
                if let Some(tx) = &t.images {
                    // A worker that has ended leaves its images unanswered: `take` reports no boxes.
                    tx.send(image.clone()).ok();
                }
            }
        }
    }

    /// The boxes of the oldest image not yet taken, waiting for the thread if it is still at it.
    pub fn take(&mut self) -> Vec<Detection> {
        match &self.kind {
            Kind::Oracle(_) => self.ready.pop_front().unwrap_or_default(),
            // The worker only stops on a runtime failure, which YoloDetector::detect already
            // answers with no boxes; a closed channel means the same.
            Kind::Learned(t) => {
                let (boxes, took) = t.boxes.recv().unwrap_or_default();
                self.busy += took;
                boxes
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracker::detect::{BBox, Class};

    /// A slow model that answers each image with a box at its stamp.
    struct Slow;

    impl Detector for Slow {
        fn detect(&mut self, image: &ColorImage) -> Vec<Detection> {
            std::thread::sleep(Duration::from_millis(20));
            vec![Detection {
                class: Class::Uav,
                confidence: 0.95,
                bbox: BBox { u0: image.stamp_s, v0: 0.0, u1: image.stamp_s + 1.0, v1: 1.0 },
            }]
        }
    }

    fn image(stamp_s: f64) -> ColorImage {
        ColorImage { stamp_s, width: 640, height: 480, rgb: vec![] }
    }

    #[test]
    fn the_thread_answers_in_the_order_the_images_went_in_and_take_waits_for_it() {
        let mut d = SimDetector {
            kind: Kind::Learned(DetectorThread::spawn(Slow).unwrap()),
            ready: VecDeque::new(),
            busy: Duration::ZERO,
        };
        for t in [0.0, 1.0, 2.0] {
            d.submit(&image(t), &OracleTruth::default());
        }
        // Taken at once, before the thread could have finished: take waits for each box.
        let got: Vec<f64> = (0..3).map(|_| d.take()[0].bbox.u0).collect();
        assert_eq!(got, [0.0, 1.0, 2.0]);
        assert!(d.busy >= Duration::from_millis(60), "busy {:?}", d.busy);
    }

    #[test]
    fn the_oracle_answers_from_the_truth_box_in_order() {
        let mut d = SimDetector::new(&DetectorSpec::default(), None, 3).unwrap();
        let truth = |x: f64| OracleTruth {
            drone: Some((BBox { u0: x, v0: 10.0, u1: x + 20.0, v1: 30.0 }, 3.0)),
            anchors: Vec::new(),
        };
        d.submit(&image(0.0), &truth(10.0));
        d.submit(&image(1.0), &OracleTruth::default());
        d.submit(&image(2.0), &truth(50.0));
        assert_eq!(d.take()[0].bbox.u0, 10.0);
        assert!(d.take().is_empty(), "no drone, no box");
        assert_eq!(d.take()[0].bbox.u0, 50.0);
        assert!(d.take().is_empty(), "nothing more submitted");
    }

    #[test]
    fn a_learned_detector_without_its_model_file_is_refused_naming_the_key() {
        let spec = DetectorSpec { kind: DetectorKind::Learned, ..Default::default() };
        assert_eq!(SimDetector::new(&spec, None, 1).err().unwrap().0, "model");
        let (key, msg) =
            SimDetector::new(&spec, Some(Path::new("/nonexistent/m.onnx")), 1).err().unwrap();
        assert_eq!(key, "model");
        assert!(!msg.is_empty());
    }
}
