//! `tandem dataset`: labelled images for the detector, in the YOLO layout LabelImg and common
//! trainers read: images/{train,val}/N.png, labels/{train,val}/N.txt (`0 cx cy w h`, normalised,
//! one line per drone, empty for backgrounds), data.yaml, and meta.csv (scene, distance, box) for
//! scoring by distance band. Every fifth image goes to val (the paper's 4:1 split).
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use sim::dataset::{DatasetSpec, Generator, Sample};

use crate::CliError;

/// The scenes the shipped detector was trained on; scenes/courtyard.xml is held out.
const TRAINING_SCENES: [&str; 3] =
    ["scenes/indoor_vicon.xml", "scenes/outdoor_field.xml", "scenes/warehouse.xml"];

#[derive(clap::Args)]
pub struct DatasetArgs {
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Images to render.
    #[arg(long, default_value_t = 12000, value_parser = crate::cli::count::<1, 1_000_000>)]
    pub n: usize,
    /// Seeds the poses, exposures and scenes drawn.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenes to render (default: the training scenes scenes/indoor_vicon.xml,
    /// scenes/outdoor_field.xml and scenes/warehouse.xml); repeatable.
    #[arg(long = "scene")]
    pub scenes: Vec<PathBuf>,
    /// The share of images without the drone.
    #[arg(long = "background-fraction", default_value_t = 0.4)]
    pub background_fraction: f64,
    /// The nearest drone, m.
    #[arg(long = "min-distance", default_value_t = 1.0)]
    pub min_distance_m: f64,
    /// The farthest drone, m.
    #[arg(long = "max-distance", default_value_t = 12.0)]
    pub max_distance_m: f64,
    /// Procedural scenes to draw from as well as the others (`tandem scene`): seeds 1 to N,
    /// indoor and outdoor in turn, written to OUT/scenes/. The shipped model was trained with 48; seeds above 100
    /// are never used for training, for scoring on scenes the model has not seen.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=10_000))]
    pub generated: u64,
    /// The share of the images the procedural scenes take together (the other scenes share the
    /// rest equally): 0.5 keeps the shipped scenes as well learned as the new ones.
    #[arg(long = "generated-share", default_value_t = 0.5)]
    pub generated_share: f64,
    /// Render each scene as a scenario does (only the exposure varies), without the per-image
    /// materials, lights, drone colours, white balance, noise and blur: for scoring sets.
    #[arg(long = "no-restyle")]
    pub no_restyle: bool,
    /// Replace the dataset already in --out (its images, labels, scenes, meta.csv and data.yaml)
    /// instead of refusing a folder that is not empty.
    #[arg(long)]
    pub replace: bool,
}

/// What a dataset is made of in its folder.
const DATASET_ENTRIES: [&str; 5] = ["images", "labels", "scenes", "meta.csv", "data.yaml"];

/// The procedural scene a dataset's `--generated` seed draws: odd seeds indoor, even outdoor.
pub fn generated_kind(seed: u64) -> sim::procedural::SceneKind {
    if seed % 2 == 1 {
        sim::procedural::SceneKind::Indoor
    } else {
        sim::procedural::SceneKind::Outdoor
    }
}

/// YOLO's label line: class, centre and size over the image size, pixel-edge coordinates.
pub fn yolo_line(b: &tracker::detect::BBox, w: u32, h: u32) -> String {
    let (w, h) = (w as f64, h as f64);
    format!(
        "0 {:.6} {:.6} {:.6} {:.6}",
        ((b.u0 + b.u1) / 2.0 + 0.5) / w,
        ((b.v0 + b.v1) / 2.0 + 0.5) / h,
        (b.u1 - b.u0) / w,
        (b.v1 - b.v0) / h
    )
}

fn write_sample(out: &Path, index: usize, scene: &str, s: &Sample) -> anyhow::Result<String> {
    let split = if index % 5 == 4 { "val" } else { "train" };
    let name = format!("{index:06}");
    let img = &s.color;
    image::save_buffer(
        out.join(format!("images/{split}/{name}.png")),
        &img.rgb,
        img.width,
        img.height,
        image::ExtendedColorType::Rgb8,
    )
    .with_context(|| format!("writing image {name}"))?;
    let label = s.label.map(|b| yolo_line(&b, img.width, img.height) + "\n").unwrap_or_default();
    std::fs::write(out.join(format!("labels/{split}/{name}.txt")), label)
        .with_context(|| format!("writing label {name}"))?;
    let (d, b) = (
        s.distance_m.map_or(String::new(), |d| format!("{d:.3}")),
        s.label.map_or(",,,".to_string(), |b| {
            format!("{:.2},{:.2},{:.2},{:.2}", b.u0, b.v0, b.u1, b.v1)
        }),
    );
    Ok(format!("{split}/{name}.png,{split},{scene},{d},{b}\n"))
}

pub fn dataset(a: DatasetArgs) -> Result<(), CliError> {
    let bad = |m: String| CliError::BadInput(anyhow::anyhow!(m));
    if a.n == 0 {
        return Err(bad("--n: expected at least one image".into()));
    }
    if !(0.0..=1.0).contains(&a.background_fraction) {
        return Err(bad(format!(
            "--background-fraction: expected 0 to 1, found {}",
            a.background_fraction
        )));
    }
    if !(a.generated_share > 0.0 && a.generated_share < 1.0) {
        return Err(bad(format!(
            "--generated-share: expected a share between 0 and 1 (both excluded), found {}",
            a.generated_share
        )));
    }
    if !(a.min_distance_m >= 0.5 && a.max_distance_m > a.min_distance_m && a.max_distance_m <= 60.0)
    {
        return Err(bad(format!(
            "--min-distance/--max-distance: expected 0.5 <= min < max <= 60 m, found {} and {}",
            a.min_distance_m, a.max_distance_m
        )));
    }
    let held: Vec<String> = std::fs::read_dir(&a.out)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with(".partial-"))
        .collect();
    if !held.is_empty() && !a.replace {
        return Err(bad(format!(
            "--out {}: the folder is not empty ({} entries, e.g. {}); a dataset goes into an empty or new folder, or give --replace to replace the one there",
            a.out.display(),
            held.len(),
            held[0]
        )));
    }
    // Rendered into a staging folder and moved into place at the end: a run stopped midway leaves
    // nothing at the final paths, and no earlier images are mixed in.
    let out = crate::output::OutDir::prepare(&a.out, "--out", &["meta.csv", "data.yaml"])?;
    let stage = out.staging();
    let mut scenes: Vec<PathBuf> = if a.scenes.is_empty() {
        TRAINING_SCENES.iter().map(PathBuf::from).collect()
    } else {
        a.scenes.clone()
    };
    if a.generated > 0 {
        let dir = stage.join("scenes");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let models = std::fs::canonicalize("scenes/models")
            .context("finding scenes/models (run tandem from the checkout's root)")?;
        for seed in 1..=a.generated {
            let scene = sim::procedural::generate(generated_kind(seed), seed, &models);
            let file = dir.join(format!("{}.xml", scene.name));
            std::fs::write(&file, &scene.mjcf)
                .with_context(|| format!("writing {}", file.display()))?;
            scenes.push(file);
        }
    }
    let spec = DatasetSpec {
        distance_m: (a.min_distance_m, a.max_distance_m),
        background_fraction: a.background_fraction,
        restyle: !a.no_restyle,
        ..Default::default()
    };
    for split in ["train", "val"] {
        for kind in ["images", "labels"] {
            let d = stage.join(kind).join(split);
            std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
        }
    }
    let bar = ProgressBar::new(a.n as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} images  {elapsed_precise} (eta {eta})")
            .expect("a valid template"),
    );
    let mut meta = String::from("file,split,scene,distance_m,u0,v0,u1,v1\n");
    let (mut labelled, mut backgrounds) = (0usize, 0usize);
    // Each scene's share of the images: the procedural ones `generated_share` together, the
    // others the rest (all of it without procedural ones), equally within each group.
    let listed = scenes.len() - a.generated as usize;
    let weight = |k: usize| match (k < listed, listed, a.generated) {
        (_, _, 0) => 1.0 / scenes.len() as f64,
        (_, 0, g) => 1.0 / g as f64,
        (true, l, _) => (1.0 - a.generated_share) / l as f64,
        (false, _, g) => a.generated_share / g as f64,
    };
    let bounds: Vec<usize> = (0..=scenes.len())
        .map(|k| ((0..k).map(weight).sum::<f64>() * a.n as f64).round() as usize)
        .map(|i| i.min(a.n))
        .collect();
    // Each scene renders its share in turn (one GPU context at a time), on this thread in
    // batches whose PNGs are encoded in parallel.
    for (k, file) in scenes.iter().enumerate() {
        let (first, last) = (bounds[k], if k + 1 == scenes.len() { a.n } else { bounds[k + 1] });
        if first == last {
            continue;
        }
        let scene = file.file_stem().map_or("scene".into(), |n| n.to_string_lossy().into_owned());
        let world = sim::world::World::load(file)?;
        let mut g =
            Generator::new(world, spec.clone(), a.seed.wrapping_mul(1000).wrapping_add(k as u64))?;
        for start in (first..last).step_by(64) {
            let mut batch = Vec::new();
            for i in start..(start + 64).min(last) {
                batch.push((i, g.sample()?));
            }
            let rows: Vec<anyhow::Result<String>> =
                batch.par_iter().map(|(i, s)| write_sample(stage, *i, &scene, s)).collect();
            for (row, (_, s)) in rows.into_iter().zip(&batch) {
                meta += &row?;
                if s.label.is_some() { labelled += 1 } else { backgrounds += 1 }
            }
            bar.inc(batch.len() as u64);
        }
    }
    bar.finish_and_clear();
    std::fs::write(stage.join("meta.csv"), meta).context("writing meta.csv")?;
    let mut yaml = String::new();
    writeln!(
        yaml,
        "# tandem dataset --n {} --seed {} --generated {} --generated-share {}{} ({} with a drone, {} backgrounds)",
        a.n,
        a.seed,
        a.generated,
        a.generated_share,
        if a.no_restyle { " --no-restyle" } else { "" },
        labelled,
        backgrounds
    )
    .ok();
    writeln!(
        yaml,
        "path: {}\ntrain: images/train\nval: images/val\nnc: 1\nnames: [\"uav\"]",
        std::fs::canonicalize(&a.out).unwrap_or(a.out.clone()).display()
    )
    .ok();
    std::fs::write(stage.join("data.yaml"), yaml).context("writing data.yaml")?;
    let written: Vec<&str> =
        DATASET_ENTRIES.into_iter().filter(|n| stage.join(n).exists()).collect();
    if a.replace {
        for name in DATASET_ENTRIES {
            let p = a.out.join(name);
            match std::fs::symlink_metadata(&p) {
                Ok(m) if m.is_dir() => std::fs::remove_dir_all(&p),
                Ok(_) => std::fs::remove_file(&p),
                Err(_) => Ok(()),
            }
            .with_context(|| format!("removing the earlier dataset's {}", p.display()))?;
        }
    }
    out.commit(&written, &[])?;
    crate::console::say!(
        "wrote {} images to {} ({labelled} with a drone, {backgrounds} without; 4:1 train/val)",
        a.n,
        a.out.display()
    )?;
    Ok(())
}
