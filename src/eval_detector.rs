//! `tandem eval-detector`: the learned detector on a labelled folder (as `tandem dataset` writes
//! it), per input size: VOC-style AP50 (all-point interpolation, IoU 0.5), precision and recall at
//! the confidence gate, inference fps (letterbox, ONNX Runtime, decoding, NMS), and AP50 per
//! distance band of the drone (the images with a drone that far) and per scene (its backgrounds
//! too, so their false positives count), with the false positives per image and the recall per
//! band at the gate, and how far the gated boxes' edges lie out of the true ones per band. The
//! analogues of the paper's Tables 1–3. `--sheet` draws the false positives and misses at the
//! gate (at the first size) on one contact sheet, to look at.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde_json::json;
use tracker::detect::BBox;
use tracker::sensors::ColorImage;
use tracker::yolo::{YoloConfig, YoloDetector};

use crate::CliError;

struct Item {
    image: ColorImage,
    truth: Vec<BBox>,
    distance_m: Option<f64>,
    scene: String,
}

fn bad(msg: String) -> CliError {
    CliError::BadInput(anyhow::anyhow!(msg))
}

/// A YOLO label file: `class cx cy w h` lines, normalised, into pixel-centre boxes.
fn read_labels(path: &Path, w: f64, h: f64) -> Result<Vec<BBox>, CliError> {
    let text = tracker::file::read_text(path, "the label file", tracker::file::TEXT_LIMIT)
        .map_err(|e| bad(format!("{}: {e}", path.display())))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: Vec<f64> =
            line.split_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|_| {
                bad(format!(
                    "{}:{}: expected `class cx cy w h` numbers, found `{line}`",
                    path.display(),
                    n + 1
                ))
            })?;
        if v.len() != 5 || v[1..].iter().any(|x| !(0.0..=1.0).contains(x)) {
            return Err(bad(format!(
                "{}:{}: expected `class cx cy w h` with coordinates in [0, 1], found `{line}`",
                path.display(),
                n + 1
            )));
        }
        if v[0] != 0.0 {
            return Err(bad(format!(
                "{}:{}: class {}: the detector has one class, 0 (the drone)",
                path.display(),
                n + 1,
                v[0]
            )));
        }
        let (cx, cy, bw, bh) = (v[1] * w, v[2] * h, v[3] * w, v[4] * h);
        out.push(BBox {
            u0: cx - bw / 2.0 - 0.5,
            v0: cy - bh / 2.0 - 0.5,
            u1: cx + bw / 2.0 - 0.5,
            v1: cy + bh / 2.0 - 0.5,
        });
    }
    Ok(out)
}

/// The images of one split, or of both with `all` (a held-out set is wholly for evaluation).
fn load(data: &Path, split: &str) -> Result<Vec<Item>, CliError> {
    if split == "all" {
        let mut items = load(data, "train")?;
        items.extend(load(data, "val")?);
        return Ok(items);
    }
    let dir = data.join("images").join(split);
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| {
            bad(format!(
                "{}: cannot read the image folder: {e} (expected a `tandem dataset` folder)",
                dir.display()
            ))
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    names.sort();
    if names.is_empty() {
        return Err(bad(format!("{}: no .png images", dir.display())));
    }
    // Each image's drone distance and scene, for the bands and the per-scene figures: meta.csv
    // (file,split,scene,distance_m,...).
    let meta_file = data.join("meta.csv");
    let meta = tracker::file::read_text(&meta_file, "meta.csv", tracker::file::CSV_LIMIT).map_err(|e| bad(format!("{}: {e}; expected the `tandem dataset` metadata (file,split,scene,distance_m,...), which the distance bands need", meta_file.display())))?;
    let mut rows = std::collections::HashMap::new();
    for (n, line) in meta.lines().enumerate().skip(1).filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        let d = f
            .get(3)
            .and_then(|d| if d.is_empty() { Some(None) } else { d.parse::<f64>().ok().map(Some) });
        let (Some(file), Some(d)) = (f.first(), d) else {
            return Err(bad(format!(
                "{}:{}: expected `file,split,scene,distance_m,...` with a distance in metres (empty for a background), found `{line}`",
                meta_file.display(),
                n + 1
            )));
        };
        rows.insert(file.to_string(), (d, f.get(2).map_or(String::new(), |s| s.to_string())));
    }
    names
        .iter()
        .map(|p| {
            tracker::file::check_regular(p, "the image")
                .map_err(|e| bad(format!("{}: {e}", p.display())))?;
            let img = image::open(p)
                .map_err(|e| bad(format!("{}: not a readable image: {e}", p.display())))?
                .to_rgb8();
            let (w, h) = img.dimensions();
            let label = data
                .join("labels")
                .join(split)
                .join(p.with_extension("txt").file_name().expect("a file name"));
            let truth = read_labels(&label, w as f64, h as f64)?;
            let key = format!("{split}/{}", p.file_name().expect("a file name").to_string_lossy());
            let (distance_m, scene) = rows
                .get(&key)
                .cloned()
                .ok_or_else(|| bad(format!("{}: no row for {key}", meta_file.display())))?;
            Ok(Item {
                image: ColorImage { stamp_s: 0.0, width: w, height: h, rgb: img.into_raw() },
                truth,
                distance_m,
                scene,
            })
        })
        .collect()
}

/// VOC all-point AP at IoU 0.5 over (score, is true positive) pairs and the number of true boxes.
fn average_precision(mut scored: Vec<(f64, bool)>, positives: usize) -> f64 {
    if positives == 0 {
        return f64::NAN;
    }
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut tp, mut fp) = (0.0, 0.0);
    let mut curve: Vec<(f64, f64)> = Vec::new();
    for (_, hit) in &scored {
        if *hit {
            tp += 1.0
        } else {
            fp += 1.0
        }
        curve.push((tp / positives as f64, tp / (tp + fp)));
    }
    // Precision made monotone from the right, integrated over recall.
    let mut ap = 0.0;
    let mut best = 0.0f64;
    let mut prev_recall = curve.last().map_or(0.0, |c| c.0);
    for (recall, precision) in curve.iter().rev() {
        ap += (prev_recall - recall) * best;
        best = best.max(*precision);
        prev_recall = *recall;
    }
    ap + prev_recall * best
}

/// Matches detections to true boxes greedily by score: (score, true positive) per detection.
fn match_image(dets: &[(f64, BBox)], truth: &[BBox]) -> Vec<(f64, bool)> {
    let mut used = vec![false; truth.len()];
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|&a, &b| dets[b].0.total_cmp(&dets[a].0));
    order
        .into_iter()
        .map(|i| {
            let best = (0..truth.len())
                .filter(|&j| !used[j])
                .map(|j| (j, dets[i].1.iou(&truth[j])))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match best {
                Some((j, iou)) if iou >= 0.5 => {
                    used[j] = true;
                    (dets[i].0, true)
                }
                _ => (dets[i].0, false),
            }
        })
        .collect()
}

/// An image's failures at the gate: its false positives (confidence, box) and the true boxes
/// no gated box matched; and, for the matched ones, how far each edge of the gated box lies
/// out of the true box (left, top, right, bottom; pixels, positive outwards).
#[derive(Debug, PartialEq)]
struct Failures {
    false_positives: Vec<(f64, BBox)>,
    misses: Vec<BBox>,
    edges_out: Vec<[f64; 4]>,
}

fn failures(dets: &[(f64, BBox)], truth: &[BBox], gate: f64) -> Failures {
    let gated: Vec<(f64, BBox)> = dets.iter().copied().filter(|(s, _)| *s > gate).collect();
    let mut order: Vec<usize> = (0..gated.len()).collect();
    order.sort_by(|&a, &b| gated[b].0.total_cmp(&gated[a].0));
    let mut used = vec![false; truth.len()];
    let (mut false_positives, mut edges_out) = (Vec::new(), Vec::new());
    for i in order {
        let best = (0..truth.len())
            .filter(|&j| !used[j])
            .map(|j| (j, gated[i].1.iou(&truth[j])))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((j, iou)) if iou >= 0.5 => {
                used[j] = true;
                let (d, t) = (gated[i].1, truth[j]);
                edges_out.push([t.u0 - d.u0, t.v0 - d.v0, d.u1 - t.u1, d.v1 - t.v1]);
            }
            _ => false_positives.push(gated[i]),
        }
    }
    let misses = (0..truth.len()).filter(|&j| !used[j]).map(|j| truth[j]).collect();
    Failures { false_positives, misses, edges_out }
}

/// The gated boxes' edges over some images: the mean distance out of the true box and the
/// spread about it (pixels), the oracle's `loosen_per_m_px` and `pixel_noise_per_m` by band.
fn edge_stats(failed: &[Failures], inside: &[usize]) -> serde_json::Value {
    let e: Vec<f64> =
        inside.iter().flat_map(|&i| failed[i].edges_out.iter().flatten()).copied().collect();
    if e.is_empty() {
        return serde_json::Value::Null;
    }
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    json!({ "boxes": e.len() / 4, "mean_out_px": mean, "sd_px": sd })
}

/// Tiles on a contact sheet, and their size.
const SHEET_TILES: usize = 48;
const TILE: (u32, u32) = (192, 144);

/// The contact sheet: a tile per failure (false positives first, most confident first, framed
/// red; then misses, framed yellow), each the failure's surroundings (twice its box, 48 px at
/// least) scaled to the tile.
fn write_sheet(
    file: &crate::output::OutFile,
    items: &[Item],
    failures: &[Failures],
) -> Result<(usize, usize), CliError> {
    let mut tiles: Vec<(usize, BBox, [u8; 3])> = Vec::new();
    let mut fps: Vec<(f64, usize, BBox)> = failures
        .iter()
        .enumerate()
        .flat_map(|(i, f)| f.false_positives.iter().map(move |(s, b)| (*s, i, *b)))
        .collect();
    fps.sort_by(|a, b| b.0.total_cmp(&a.0));
    tiles.extend(fps.iter().map(|&(_, i, b)| (i, b, [230, 30, 30])));
    let misses: Vec<(usize, BBox)> = failures
        .iter()
        .enumerate()
        .flat_map(|(i, f)| f.misses.iter().map(move |b| (i, *b)))
        .collect();
    // A share of the sheet for each kind, when both have more than their half.
    let half = SHEET_TILES / 2;
    let n_fp = tiles.len().min(SHEET_TILES - misses.len().min(half));
    tiles.truncate(n_fp);
    tiles.extend(misses.iter().take(SHEET_TILES - n_fp).map(|&(i, b)| (i, b, [240, 220, 20])));
    let cols = 8u32;
    let rows = (tiles.len() as u32).div_ceil(cols).max(1);
    let mut sheet = image::RgbImage::new(cols * TILE.0, rows * TILE.1);
    for (k, &(i, b, colour)) in tiles.iter().enumerate() {
        let it = &items[i];
        let img = image::RgbImage::from_raw(it.image.width, it.image.height, it.image.rgb.clone())
            .expect("an image of its own size");
        let (cu, cv) = b.center();
        let side = (2.0 * b.width().max(b.height())).max(48.0);
        let (w, h) = (side * TILE.0 as f64 / TILE.1 as f64, side);
        let (u0, v0) = ((cu - w / 2.0).max(0.0), (cv - h / 2.0).max(0.0));
        let (cw, ch) = (w.min(it.image.width as f64 - u0), h.min(it.image.height as f64 - v0));
        let crop = image::imageops::crop_imm(
            &img,
            u0 as u32,
            v0 as u32,
            cw.max(1.0) as u32,
            ch.max(1.0) as u32,
        )
        .to_image();
        let mut tile =
            image::imageops::resize(&crop, TILE.0, TILE.1, image::imageops::FilterType::Triangle);
        let (sx, sy) = (TILE.0 as f64 / cw.max(1.0), TILE.1 as f64 / ch.max(1.0));
        let frame = BBox {
            u0: (b.u0 - u0) * sx,
            v0: (b.v0 - v0) * sy,
            u1: (b.u1 - u0) * sx,
            v1: (b.v1 - v0) * sy,
        };
        for (x, y, p) in tile.enumerate_pixels_mut() {
            let (x, y) = (x as f64, y as f64);
            let inside = x >= frame.u0 - 1.0
                && x <= frame.u1 + 1.0
                && y >= frame.v0 - 1.0
                && y <= frame.v1 + 1.0;
            let edge = inside
                && ((x - frame.u0).abs() <= 1.0
                    || (x - frame.u1).abs() <= 1.0
                    || (y - frame.v0).abs() <= 1.0
                    || (y - frame.v1).abs() <= 1.0);
            if edge {
                *p = image::Rgb(colour);
            }
        }
        let (col, row) = (k as u32 % cols, k as u32 / cols);
        image::imageops::replace(&mut sheet, &tile, (col * TILE.0) as i64, (row * TILE.1) as i64);
    }
    sheet
        .save_with_format(file.partial(), image::ImageFormat::Png)
        .map_err(|e| bad(format!("{}: cannot write the sheet: {e}", file.path().display())))?;
    Ok((n_fp, tiles.len() - n_fp))
}

#[derive(clap::Args)]
pub struct EvalDetectorArgs {
    /// The labelled folder (from `tandem dataset`).
    #[arg(long)]
    data: PathBuf,
    /// The ONNX model.
    #[arg(long, default_value = "models/uav_detector.onnx")]
    model: PathBuf,
    /// Input sizes to score, each a multiple of 32.
    #[arg(long, value_delimiter = ',', default_value = "320,416,512,608", value_parser = crate::cli::input_size)]
    sizes: Vec<u32>,
    /// ONNX Runtime's inference threads.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::threads)]
    threads: usize,
    /// The confidence gate for precision and recall (the scenarios' `detector.confidence_gate`).
    #[arg(long, default_value_t = sim::detector::DetectorSpec::default().confidence_gate)]
    gate: f64,
    /// Which images: train, val, or all (a held-out set).
    #[arg(long, default_value = "val", value_parser = ["train", "val", "all"])]
    split: String,
    /// Draw the false positives and misses at the gate (at the first size) on a contact sheet.
    #[arg(long, value_name = "FILE.png")]
    sheet: Option<PathBuf>,
}

pub fn eval_detector(a: EvalDetectorArgs) -> Result<(), CliError> {
    let EvalDetectorArgs { data, model, sizes, threads, gate, split, sheet } = a;
    let (data, model, sizes, split) =
        (data.as_path(), model.as_path(), sizes.as_slice(), split.as_str());
    if !(0.0..1.0).contains(&gate) {
        return Err(bad(format!("--gate: expected a confidence in [0, 1), found {gate}")));
    }
    let mut sheet =
        sheet.as_deref().map(|f| crate::output::OutFile::prepare(f, "--sheet")).transpose()?;
    let items = load(data, split)?;
    // The far bands also together: the scene goals' 7–12 m.
    let bands = [(1.0, 3.0), (3.0, 5.0), (5.0, 7.0), (7.0, 10.0), (10.0, 12.5), (7.0, 12.5)];
    let mut results = Vec::new();
    for &size in sizes {
        let mut det = YoloDetector::load(
            model,
            &sim::detector::ort_library(),
            YoloConfig { input_size: size, threads, ..Default::default() },
        )
        .map_err(bad)?;
        det.try_detect(&items[0].image).map_err(bad)?; // warm-up, not timed
        let started = Instant::now();
        let mut per_image = Vec::with_capacity(items.len());
        for it in &items {
            let d = det.try_detect(&it.image).map_err(bad)?;
            per_image.push(d.iter().map(|d| (d.confidence, d.bbox)).collect::<Vec<_>>());
        }
        let fps = items.len() as f64 / started.elapsed().as_secs_f64();
        let positives: usize = items.iter().map(|i| i.truth.len()).sum();
        // Each image's detections matched once; the bands reuse the matches.
        let matched: Vec<Vec<(f64, bool)>> =
            items.iter().zip(&per_image).map(|(it, d)| match_image(d, &it.truth)).collect();
        let all: Vec<(f64, bool)> = matched.iter().flatten().copied().collect();
        let tp = all.iter().filter(|(s, hit)| *s > gate && *hit).count() as f64;
        let fp = all.iter().filter(|(s, hit)| *s > gate && !*hit).count() as f64;
        let failed: Vec<Failures> =
            items.iter().zip(&per_image).map(|(it, d)| failures(d, &it.truth, gate)).collect();
        if let Some(file) = sheet.take() {
            let (f, m) = write_sheet(&file, &items, &failed)?;
            let shown = file.path().display().to_string();
            file.commit()?;
            crate::console::note!("wrote {shown}: {f} false positives, {m} misses at the gate");
        }
        // Recall at the gate per band: the oracle's `miss_by_range` is one minus it.
        let recall_in = |inside: &[usize]| {
            let boxes: usize = inside.iter().map(|&i| items[i].truth.len()).sum();
            let missed: usize = inside.iter().map(|&i| failed[i].misses.len()).sum();
            (boxes > 0).then(|| 1.0 - missed as f64 / boxes as f64)
        };
        // AP50 over a subset of the images (its backgrounds' false positives included).
        let subset = |inside: Vec<usize>| {
            let pos: usize = inside.iter().map(|&i| items[i].truth.len()).sum();
            let scored: Vec<(f64, bool)> =
                inside.iter().flat_map(|&i| matched[i].iter().copied()).collect();
            let ap = average_precision(scored, pos);
            json!({ "images": inside.len(), "boxes": pos, "ap50": if ap.is_nan() { serde_json::Value::Null } else { json!(ap) } })
        };
        // Per band the images with a drone that far, each figure over them.
        let (mut by_band, mut recall_by_band, mut edges_by_band) =
            (serde_json::Map::new(), serde_json::Map::new(), serde_json::Map::new());
        for &(lo, hi) in &bands {
            let inside: Vec<usize> = (0..items.len())
                .filter(|&i| items[i].distance_m.is_some_and(|d| d >= lo && d < hi))
                .collect();
            let band = format!("{lo:.0}-{hi:.0}m");
            recall_by_band.insert(band.clone(), json!(recall_in(&inside)));
            edges_by_band.insert(band.clone(), edge_stats(&failed, &inside));
            by_band.insert(band, subset(inside));
        }
        let mut scenes: Vec<&str> = items.iter().map(|i| i.scene.as_str()).collect();
        scenes.sort();
        scenes.dedup();
        let by_scene: serde_json::Map<String, serde_json::Value> = scenes
            .iter()
            .map(|&s| {
                (s.to_string(), subset((0..items.len()).filter(|&i| items[i].scene == s).collect()))
            })
            .collect();
        results.push(json!({
            "input_size": size,
            "ap50": average_precision(all, positives),
            "precision": if tp + fp > 0.0 { tp / (tp + fp) } else { 0.0 },
            "recall": tp / positives.max(1) as f64,
            "false_positives_per_image": fp / items.len() as f64,
            "fps": fps,
            "gate": gate,
            "images": items.len(),
            "boxes": positives,
            "ap50_by_distance": by_band,
            "recall_by_distance": recall_by_band,
            "box_edges_by_distance": edges_by_band,
            "ap50_by_scene": by_scene,
        }));
    }
    crate::console::say!("{}", serde_json::to_string_pretty(&results).context("serialising")?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_precision_of_known_rankings() {
        assert!((average_precision(vec![(0.9, true), (0.8, true)], 2) - 1.0).abs() < 1e-12);
        // One hit, then a miss, then a hit: precision 1 up to recall 0.5, 2/3 up to 1.
        assert!(
            (average_precision(vec![(0.9, true), (0.8, false), (0.7, true)], 2)
                - (0.5 + 0.5 * 2.0 / 3.0))
                .abs()
                < 1e-12
        );
        assert!(
            (average_precision(vec![(0.9, true)], 2) - 0.5).abs() < 1e-12,
            "a missed box caps recall"
        );
    }

    #[test]
    fn failures_at_the_gate_are_the_unmatched_boxes_either_way() {
        let t = BBox { u0: 0.0, v0: 0.0, u1: 10.0, v1: 10.0 };
        let far = BBox { u0: 50.0, v0: 50.0, u1: 60.0, v1: 60.0 };
        let f = failures(&[(0.95, far), (0.5, t)], &[t], 0.9);
        assert_eq!((f.false_positives, f.misses), (vec![(0.95, far)], vec![t]), "below the gate");
        let loose = BBox { u0: -1.0, v0: -1.0, u1: 11.0, v1: 10.5 };
        let f = failures(&[(0.95, loose)], &[t], 0.9);
        assert_eq!((f.false_positives, f.misses), (vec![], vec![]));
        assert_eq!(
            f.edges_out,
            vec![[1.0, 1.0, 1.0, 0.5]],
            "each edge's distance out of the truth"
        );
    }

    #[test]
    fn a_box_matches_once() {
        let t = BBox { u0: 0.0, v0: 0.0, u1: 10.0, v1: 10.0 };
        let m = match_image(&[(0.9, t), (0.8, t)], &[t]);
        assert_eq!(m, vec![(0.9, true), (0.8, false)]);
    }
}
