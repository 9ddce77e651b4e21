//! The learned detector: a YOLO-style ONNX model (trained by models/train.py) run through ONNX
//! Runtime. The image is letterboxed to the input size as in training (scaled to fit, centred on
//! grey 114), the graph returns decoded rows (score, cx, cy, w, h) in input pixels, and the rows
//! above a score floor go through non-maximum suppression; the confidence gate is the caller's.
use std::path::Path;
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::TensorRef;

use crate::detect::{BBox, Class, Detection, Detector};
use crate::sensors::ColorImage;

/// How the learned detector runs (in a scenario, the `[detector.learned]` table).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct YoloConfig {
    /// Square input side, a multiple of 32 (default 416; the paper's Tables 1–3: 320, 416, 512, 608).
    pub input_size: u32,
    /// ONNX Runtime's intra-op threads (default 2).
    pub threads: usize,
    /// Rows below this score are dropped before NMS (default 0.05).
    pub score_floor: f64,
    /// Boxes overlapping a better one by more than this IoU are suppressed (default 0.45).
    pub nms_iou: f64,
}

impl Default for YoloConfig {
    fn default() -> Self {
        YoloConfig { input_size: 416, threads: 2, score_floor: 0.05, nms_iou: 0.45 }
    }
}

pub struct YoloDetector {
    session: Session,
    pub cfg: YoloConfig,
}

static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// Loads ONNX Runtime from `library` once per process.
fn environment(library: &Path) -> Result<&'static ort::environment::Environment, String> {
    ENVIRONMENT
        .get_or_init(|| {
            if !library.is_file() {
                return Err(format!("{}: the ONNX Runtime library is missing (run `make setup`, or set ORT_DYLIB_PATH)", library.display()));
            }
            ort::init_from(library).map_err(|e| format!("{}: cannot load ONNX Runtime: {e}", library.display()))?.with_name("tandem").build().map_err(|e| format!("starting ONNX Runtime: {e}"))
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// Triangle-filter taps per output index (first source index, normalised weights), for a resize
/// from `src` to `dst` samples; the filter widens with the scale so a reduction averages.
fn triangle_taps(src: u32, dst: u32) -> Vec<(usize, Vec<f32>)> {
    let ratio = src as f32 / dst as f32;
    let widen = ratio.max(1.0);
    (0..dst)
        .map(|o| {
            let centre = (o as f32 + 0.5) * ratio;
            let left = ((centre - widen).floor() as i64).clamp(0, src as i64 - 1);
            let right = ((centre + widen).ceil() as i64).clamp(left + 1, src as i64);
            let mut w: Vec<f32> = (left..right)
                .map(|i| (1.0 - ((i as f32 - (centre - 0.5)) / widen).abs()).max(0.0))
                .collect();
            let sum = w.iter().fold(0.0f32, |s, x| s + x);
            w.iter_mut().for_each(|x| *x /= sum);
            (left as usize, w)
        })
        .collect()
}

/// An RGB image resized with the triangle filter: the numbers of the `image` crate's
/// `resize(.., FilterType::Triangle)` (down the columns first in f32, then along the rows, rounded), which the
/// model's evaluation used, without its per-pixel generic calls (it was a sixth of the loop's CPU).
fn resize_rgb(rgb: &[u8], w: u32, h: u32, nw: u32, nh: u32) -> Vec<u8> {
    let (w, nw_, nh_) = (w as usize, nw as usize, nh as usize);
    let mut tmp = vec![0f32; w * nh_ * 3];
    for (row, (left, ws)) in tmp.chunks_exact_mut(w * 3).zip(triangle_taps(h, nh)) {
        for (i, wt) in ws.iter().enumerate() {
            let src = &rgb[(left + i) * w * 3..(left + i + 1) * w * 3];
            row.iter_mut().zip(src).for_each(|(t, &p)| *t += p as f32 * wt);
        }
    }
    let taps = triangle_taps(w as u32, nw);
    let mut out = vec![0u8; nw_ * nh_ * 3];
    for (dst, src) in out.chunks_exact_mut(nw_ * 3).zip(tmp.chunks_exact(w * 3)) {
        for (px, (left, ws)) in dst.chunks_exact_mut(3).zip(&taps) {
            let mut t = [0f32; 3];
            for (p, wt) in src[left * 3..].chunks_exact(3).zip(ws) {
                t = [t[0] + p[0] * wt, t[1] + p[1] * wt, t[2] + p[2] * wt];
            }
            for (o, v) in px.iter_mut().zip(t) {
                *o = v.clamp(0.0, 255.0).round() as u8;
            }
        }
    }
    out
}

/// The letterboxed input as CHW floats in [0, 1], with the scale and padding used.
pub fn letterbox(img: &ColorImage, size: u32) -> (Vec<f32>, f64, (u32, u32)) {
    let s = size as f64 / img.width.max(img.height) as f64;
    let (nw, nh) =
        (((img.width as f64) * s).round() as u32, ((img.height as f64) * s).round() as u32);
    let resized = if (nw, nh) == (img.width, img.height) {
        img.rgb.clone()
    } else {
        resize_rgb(&img.rgb, img.width, img.height, nw, nh)
    };
    let (px, py) = ((size - nw) / 2, (size - nh) / 2);
    let plane = (size * size) as usize;
    let mut chw = vec![114.0 / 255.0; 3 * plane];
    // Row by row: no division per pixel.
    for (y, row) in resized.chunks_exact(3 * nw as usize).enumerate() {
        let start = ((y as u32 + py) * size + px) as usize;
        for c in 0..3 {
            let dst = &mut chw[c * plane + start..c * plane + start + nw as usize];
            dst.iter_mut().zip(row.chunks_exact(3)).for_each(|(d, p)| *d = p[c] as f32 / 255.0);
        }
    }
    (chw, s, (px, py))
}

/// Greedy non-maximum suppression, best score first.
pub fn nms(mut dets: Vec<Detection>, iou: f64) -> Vec<Detection> {
    dets.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    let mut kept: Vec<Detection> = Vec::new();
    for d in dets {
        if kept.iter().all(|k| k.bbox.iou(&d.bbox) <= iou) {
            kept.push(d);
        }
    }
    kept
}

/// That the graph is the detector `models/train.py` exports: one float image input [1, 3, H, W]
/// and a first output of rows (score, cx, cy, w, h), [1, N, 5]; dimensions may be dynamic (-1).
fn check_signature(session: &Session) -> Result<(), String> {
    use ort::value::TensorElementType::Float32;
    let fits = |shape: &[i64], want: &[i64]| {
        shape.len() == want.len()
            && shape.iter().zip(want).all(|(s, w)| *s == -1 || *w == -1 || s == w)
    };
    let describe =
        |o: &ort::value::Outlet| match (o.dtype().tensor_type(), o.dtype().tensor_shape()) {
            (Some(t), Some(s)) => format!("`{}`: {t:?} {:?}", o.name(), &s[..]),
            _ => format!("`{}`: not a tensor", o.name()),
        };
    let [input] = session.inputs() else {
        let found: Vec<String> = session.inputs().iter().map(describe).collect();
        return Err(format!(
            "expected one input (a float image [1, 3, H, W]), found {}: {}",
            found.len(),
            found.join(", ")
        ));
    };
    let image_ok = input.dtype().tensor_type() == Some(Float32)
        && input.dtype().tensor_shape().is_some_and(|s| fits(s, &[1, 3, -1, -1]));
    if !image_ok {
        return Err(format!(
            "expected a float image input [1, 3, H, W], found {}",
            describe(input)
        ));
    }
    let Some(output) = session.outputs().first() else {
        return Err("the graph has no output; expected rows [1, N, 5]".into());
    };
    let rows_ok = output.dtype().tensor_type() == Some(Float32)
        && output.dtype().tensor_shape().is_some_and(|s| fits(s, &[1, -1, 5]));
    if !rows_ok {
        return Err(format!(
            "expected a float output of rows (score, cx, cy, w, h) [1, N, 5], found {}",
            describe(output)
        ));
    }
    Ok(())
}

impl YoloDetector {
    /// Opens the model; a missing or malformed file is an error naming it.
    pub fn load(model: &Path, library: &Path, cfg: YoloConfig) -> Result<YoloDetector, String> {
        if cfg.input_size == 0 || !cfg.input_size.is_multiple_of(32) {
            return Err(format!("input size {}: expected a multiple of 32", cfg.input_size));
        }
        // ONNX files are protobufs, which cannot exceed 2 GiB.
        crate::file::check_regular(model, "the detector model")
            .and_then(|len| {
                (len <= 2 << 30).then_some(()).ok_or_else(|| {
                    format!("the detector model is {len} bytes: no ONNX file is over 2 GiB")
                })
            })
            .map_err(|e| {
                format!("{}: {e} (an .onnx file from models/train.py)", model.display())
            })?;
        let env = environment(library)?;
        let session = Session::builder(env)
            .and_then(|b| b.with_intra_threads(cfg.threads.max(1)).map_err(Into::into))
            // Idle workers spinning between frames would take the cores the renderer needs.
            .and_then(|b| b.with_intra_op_spinning(false).map_err(Into::into))
            .and_then(|mut b| b.commit_from_file(model))
            .map_err(|e| format!("{}: not a usable ONNX detector: {e}", model.display()))?;
        check_signature(&session)
            .map_err(|e| format!("{}: not a detector of this kind: {e}", model.display()))?;
        Ok(YoloDetector { session, cfg })
    }

    /// The graph's rows (score, cx, cy, w, h) for a CHW input of side `size`.
    pub fn raw(&mut self, chw: &[f32], size: u32) -> Result<Vec<[f32; 5]>, String> {
        let shape = [1usize, 3, size as usize, size as usize];
        let input =
            TensorRef::from_array_view((shape, chw)).map_err(|e| format!("input tensor: {e}"))?;
        let outputs = self
            .session
            .run(ort::inputs![input])
            .map_err(|e| format!("running the detector: {e}"))?;
        let (shape, data) =
            outputs[0].try_extract_tensor::<f32>().map_err(|e| format!("detector output: {e}"))?;
        if shape.len() != 3 || shape[2] != 5 {
            return Err(format!("detector output shape {shape:?}: expected [1, N, 5]"));
        }
        Ok(data.chunks_exact(5).map(|r| [r[0], r[1], r[2], r[3], r[4]]).collect())
    }

    /// Boxes in the original image (pixel-centre coordinates) after NMS, all scores above the floor.
    pub fn try_detect(&mut self, img: &ColorImage) -> Result<Vec<Detection>, String> {
        let size = self.cfg.input_size;
        let (chw, s, (px, py)) = letterbox(img, size);
        let rows = self.raw(&chw, size)?;
        let (w, h) = (img.width as f64 - 1.0, img.height as f64 - 1.0);
        let dets = rows
            .iter()
            .filter(|r| r[0] as f64 >= self.cfg.score_floor)
            .filter_map(|r| {
                let (cx, cy, bw, bh) = (
                    (r[1] as f64 - px as f64) / s,
                    (r[2] as f64 - py as f64) / s,
                    r[3] as f64 / s,
                    r[4] as f64 / s,
                );
                // Pixel edges to pixel centres: shift by half a pixel.
                let b = BBox {
                    u0: (cx - bw / 2.0 - 0.5).max(0.0),
                    v0: (cy - bh / 2.0 - 0.5).max(0.0),
                    u1: (cx + bw / 2.0 - 0.5).min(w),
                    v1: (cy + bh / 2.0 - 0.5).min(h),
                };
                (b.u1 > b.u0 && b.v1 > b.v0).then_some(Detection {
                    class: Class::Uav,
                    confidence: r[0] as f64,
                    bbox: b,
                })
            })
            .collect();
        Ok(nms(dets, self.cfg.nms_iou))
    }
}

impl Detector for YoloDetector {
    fn detect(&mut self, image: &ColorImage) -> Vec<Detection> {
        // A model that loaded and ran once does not fail later short of the runtime breaking;
        // then no box is the honest answer for this frame.
        self.try_detect(image).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(confidence: f64, u0: f64) -> Detection {
        Detection {
            class: Class::Uav,
            confidence,
            bbox: BBox { u0, v0: 0.0, u1: u0 + 10.0, v1: 10.0 },
        }
    }

    #[test]
    fn resize_matches_the_image_crates_triangle_filter_bit_for_bit() {
        let mut state = 7u32;
        for (w, h, nw, nh) in
            [(640, 480, 416, 312), (640, 480, 320, 240), (97, 61, 50, 31), (30, 20, 45, 33)]
        {
            let rgb: Vec<u8> = (0..w * h * 3)
                .map(|_| {
                    state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (state >> 24) as u8
                })
                .collect();
            let theirs = image::imageops::resize(
                &image::RgbImage::from_raw(w, h, rgb.clone()).unwrap(),
                nw,
                nh,
                image::imageops::FilterType::Triangle,
            );
            assert!(resize_rgb(&rgb, w, h, nw, nh) == theirs.into_raw(), "{w}x{h} to {nw}x{nh}");
        }
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes() {
        let kept = nms(vec![det(0.5, 0.0), det(0.9, 1.0), det(0.8, 30.0), det(0.7, 2.0)], 0.45);
        assert_eq!(kept.len(), 2);
        assert_eq!((kept[0].confidence, kept[1].confidence), (0.9, 0.8));
    }

    #[test]
    fn letterbox_centres_the_image_on_grey() {
        let img =
            ColorImage { stamp_s: 0.0, width: 640, height: 480, rgb: vec![255; 640 * 480 * 3] };
        let (chw, s, (px, py)) = letterbox(&img, 416);
        assert_eq!((s, px, py), (0.65, 0, 52));
        let at = |c: usize, x: u32, y: u32| chw[c * 416 * 416 + (y * 416 + x) as usize];
        assert!((at(0, 200, 10) - 114.0 / 255.0).abs() < 1e-6, "padding above");
        assert!((at(1, 200, 200) - 1.0).abs() < 1e-6, "image in the middle");
    }

    #[test]
    fn a_missing_model_is_an_error_not_a_panic() {
        let e = YoloDetector::load(
            Path::new("/nonexistent/model.onnx"),
            Path::new("/nonexistent/lib.so"),
            YoloConfig::default(),
        )
        .err()
        .unwrap();
        assert!(e.contains("model.onnx") && e.contains("not found"), "{e}");
        assert!(
            YoloDetector::load(
                Path::new("x.onnx"),
                Path::new("y.so"),
                YoloConfig { input_size: 100, ..Default::default() }
            )
            .err()
            .unwrap()
            .contains("multiple of 32")
        );
    }
}
