//! The detector the loop runs: the ground-truth oracle or the learned model, behind one call.
//! The learned model runs on a thread of its own: an image handed over at a detector tick is
//! processed while the loop renders, casts rays and steps the physics, and its boxes are taken
//! when the modelled latency has passed, in the order the images went in. The loop waits when the
//! boxes are not ready yet, so what it gets never depends on the thread's timing.
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tracker::detect::{BBox, Detection, Detector};
use tracker::sensors::ColorImage;
use tracker::yolo::{YoloConfig, YoloDetector};

use crate::error::Result;
use crate::oracle::OracleDetector;
use crate::scenario::{DetectorKind, Scenario};

/// The ONNX Runtime library: `ORT_DYLIB_PATH`, else where `make setup` puts it.
pub fn ort_library() -> PathBuf {
    std::env::var_os("ORT_DYLIB_PATH").map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/onnxruntime/libonnxruntime.so.1.32.0")), PathBuf::from)
}

/// The learned detector's thread: images in, their boxes out, first in first out.
struct DetectorThread {
    images: Option<mpsc::Sender<ColorImage>>,
    boxes: mpsc::Receiver<(Vec<Detection>, Duration)>,
    worker: Option<JoinHandle<()>>,
}

impl DetectorThread {
    fn spawn(mut model: YoloDetector) -> std::io::Result<DetectorThread> {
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
    Oracle(OracleDetector),
    Learned(DetectorThread),
}

impl SimDetector {
    pub fn new(sc: &Scenario) -> Result<SimDetector> {
        let d = &sc.cfg.detector;
        let kind = match d.kind {
            DetectorKind::Oracle => Kind::Oracle(OracleDetector::new(sc.oracle_spec(), sc.cfg.seed ^ 0x0AC1E)),
            DetectorKind::Learned => {
                let model = sc.detector_model().expect("validated: a learned detector has a model");
                let cfg = YoloConfig { input_size: d.input_size, threads: d.threads, ..Default::default() };
                let yolo = YoloDetector::load(&model, &ort_library(), cfg).map_err(|msg| sc.err("detector.model", msg))?;
                Kind::Learned(DetectorThread::spawn(yolo).map_err(|e| sc.err("detector", format!("cannot start the detector's thread: {e}")))?)
            }
        };
        Ok(SimDetector { kind, ready: VecDeque::new(), busy: Duration::ZERO })
    }

    /// Hands an image over; the oracle is told the drone's true box in it. Its boxes come back
    /// from `take`, in the order the images were submitted.
    pub fn submit(&mut self, image: &ColorImage, truth: Option<BBox>) {
        match &mut self.kind {
            Kind::Oracle(o) => {
                o.truth = truth;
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
