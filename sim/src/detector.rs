//! The detector the loop runs: the ground-truth oracle or the learned model, behind one call.
use std::path::PathBuf;

use tracker::detect::{BBox, Detection, Detector};
use tracker::sensors::ColorImage;
use tracker::yolo::{YoloConfig, YoloDetector};

use crate::error::{Error, Result};
use crate::oracle::OracleDetector;
use crate::scenario::{DetectorKind, Scenario};

/// The ONNX Runtime library: `ORT_DYLIB_PATH`, else where `make setup` puts it.
pub fn ort_library() -> PathBuf {
    std::env::var_os("ORT_DYLIB_PATH").map_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/onnxruntime/libonnxruntime.so.1.32.0")), PathBuf::from)
}

pub enum SimDetector {
    Oracle(OracleDetector),
    Learned(YoloDetector),
}

impl SimDetector {
    pub fn new(sc: &Scenario) -> Result<SimDetector> {
        let d = &sc.cfg.detector;
        Ok(match d.kind {
            DetectorKind::Oracle => SimDetector::Oracle(OracleDetector::new(sc.oracle_spec(), sc.cfg.seed ^ 0x0AC1E)),
            DetectorKind::Learned => {
                let model = sc.detector_model().expect("validated: a learned detector has a model");
                let cfg = YoloConfig { input_size: d.input_size, threads: d.threads, ..Default::default() };
                SimDetector::Learned(YoloDetector::load(&model, &ort_library(), cfg).map_err(|msg| Error::Scenario { file: sc.file.clone(), key: "detector.model".into(), msg })?)
            }
        })
    }

    /// Boxes for an image; the oracle is told the drone's true box in it.
    pub fn detect(&mut self, image: &ColorImage, truth: Option<BBox>) -> Vec<Detection> {
        match self {
            SimDetector::Oracle(o) => {
                o.truth = truth;
                o.detect(image)
            }
            SimDetector::Learned(y) => y.detect(image),
        }
    }
}
