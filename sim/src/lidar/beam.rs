//! The Avia's beam is not a line: it diverges 0.28° (vertical) × 0.03° (horizontal). Its footprint
//! is sampled by sub-rays along the wide axis, each weighted by the beam's Gaussian profile; what
//! each one hits returns energy ∝ weight · reflectivity · cos(incidence) / range². Echoes closer
//! together than the pulse merge into one at their energy-weighted range (so a beam across the
//! airframe's edge with the wall near behind returns a point between them); of the echoes left the
//! first one detected is reported (the Avia's first-return mode). An echo is detected with a
//! probability that falls with range and reflectivity from the Avia's figure: 190 m at 10 %.
//! Partly transparent surfaces (the propeller discs) return their opacity's share and let the rest
//! through.
use nalgebra::{Point3, Vector3};

use super::raycast::{Hit, RayScene};
use crate::world::World;

/// The beam: the scenario's `[lidar.beam]`. Defaults: the Avia's datasheet.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct BeamSpec {
    /// Full divergence along the wide (vertical) axis, degrees (Avia: 0.28); the 0.03° axis is
    /// taken as a line.
    pub divergence_deg: f64,
    /// Sub-rays across the footprint (default 3; 1: an infinitely thin ray, no mixed returns).
    pub sub_rays: u32,
    /// Echoes closer than this merge into one return, m (default 1.0: a pulse of about 7 ns).
    pub merge_m: f64,
    /// The range at which a full-footprint echo off a 10 % target at normal incidence is detected
    /// with probability 1 − 1/e, m (Avia: 190).
    pub range_at_10_percent_m: f64,
}

impl Default for BeamSpec {
    fn default() -> Self {
        BeamSpec { divergence_deg: 0.28, sub_rays: 3, merge_m: 1.0, range_at_10_percent_m: 190.0 }
    }
}

impl BeamSpec {
    /// The first value out of range, as (key within `[lidar]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let check = |ok: bool, key: &'static str, msg: &str| {
            if ok { Ok(()) } else { Err((key, msg.to_string())) }
        };
        check(
            self.divergence_deg.is_finite() && (0.0..=10.0).contains(&self.divergence_deg),
            "beam.divergence_deg",
            "expected 0 to 10 degrees",
        )?;
        check((1..=31).contains(&self.sub_rays), "beam.sub_rays", "expected 1 to 31 sub-rays")?;
        check(
            self.merge_m.is_finite() && self.merge_m >= 0.0,
            "beam.merge_m",
            "expected a non-negative length",
        )?;
        check(
            self.range_at_10_percent_m.is_finite() && self.range_at_10_percent_m > 0.0,
            "beam.range_at_10_percent_m",
            "expected a positive range",
        )
    }

    /// Each sub-ray's angle off the beam axis (radians) and weight (summing to 1): the footprint
    /// between the profile's 1/e² points.
    pub fn sub_rays(&self) -> Vec<(f64, f64)> {
        let n = self.sub_rays as usize;
        let half = self.divergence_deg.to_radians() / 2.0;
        let offsets: Vec<f64> = (0..n)
            .map(|i| if n == 1 { 0.0 } else { -half + 2.0 * half * i as f64 / (n - 1) as f64 })
            .collect();
        let w: Vec<f64> = offsets
            .iter()
            .map(|&a| if half > 0.0 { (-2.0 * (a / half).powi(2)).exp() } else { 1.0 })
            .collect();
        let sum: f64 = w.iter().sum();
        offsets.into_iter().zip(w).map(|(a, w)| (a, w / sum)).collect()
    }
}

/// What the sensor reports for one shot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Return {
    pub distance_m: f64,
    /// The geom that returned most of the echo's energy, and its normal.
    pub geom: usize,
    pub normal: Vector3<f64>,
    /// Σ weight · reflectivity · cos(incidence) of the echo: 1 for a white wall filling the
    /// footprint head-on; the intensity is 100 times this.
    pub strength: f64,
}

/// One sub-ray's echo: range, its share of the shot's strength, and what made it.
struct Echo {
    range: f64,
    strength: f64,
    hit: Hit,
}

fn echoes_of(
    scene: &RayScene,
    world: &World,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    weight: f64,
    max_m: f64,
    out: &mut Vec<Echo>,
) {
    let (mut from, mut left, mut travelled) = (*origin, weight, 0.0);
    // At most a few layers: a propeller disc, then what is behind it.
    for _ in 0..3 {
        let Some(hit) = scene.cast(world, &from, dir, max_m - travelled) else { return };
        let opacity = scene.opacity(hit.geom);
        let range = travelled + hit.distance_m;
        let strength = left * opacity * scene.reflectivity(hit.geom) * hit.normal.dot(dir).abs();
        out.push(Echo { range, strength, hit });
        left *= 1.0 - opacity;
        if left <= 1e-6 {
            return;
        }
        travelled = range + 1e-4;
        from = origin + dir * travelled;
    }
}

/// The return of the shot along `dir` from `origin`, `across` the unit vector of the footprint's
/// wide axis; `uniform` in [0, 1) draws the detection. None: nothing detected.
#[allow(clippy::too_many_arguments)]
pub fn shoot(
    scene: &RayScene,
    world: &World,
    spec: &BeamSpec,
    subs: &[(f64, f64)],
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    across: &Vector3<f64>,
    max_m: f64,
    uniform: impl Fn(usize) -> f64,
) -> Option<Return> {
    let sub_dir = |a: f64| (dir + across * a.tan()).normalize();
    let mut echoes = Vec::with_capacity(subs.len() + 1);
    let (first, last) = (subs[0], subs[subs.len() - 1]);
    echoes_of(scene, world, origin, &sub_dir(first.0), first.1, max_m, &mut echoes);
    if subs.len() > 1 {
        let n = echoes.len();
        echoes_of(scene, world, origin, &sub_dir(last.0), last.1, max_m, &mut echoes);
        // The footprint's two edges on one opaque surface: so is all between (to the curvature
        // of a 1.5 cm strip at 3 m), and the other sub-rays need not be cast.
        let same = n == 1
            && echoes.len() == 2
            && echoes[0].hit.geom == echoes[1].hit.geom
            && scene.opacity(echoes[0].hit.geom) >= 1.0
            && (echoes[0].range - echoes[1].range).abs() < spec.merge_m;
        if same {
            let (a, b) = (&echoes[0], &echoes[1]);
            let range = 0.5 * (a.range + b.range);
            let strength = scene.reflectivity(a.hit.geom)
                * 0.5
                * (a.hit.normal.dot(dir).abs() + b.hit.normal.dot(dir).abs());
            echoes[0] = Echo { range, strength, hit: a.hit };
            echoes.truncate(1);
        } else {
            for &(a, w) in &subs[1..subs.len() - 1] {
                echoes_of(scene, world, origin, &sub_dir(a), w, max_m, &mut echoes);
            }
        }
    }
    echoes.sort_by(|a, b| a.range.total_cmp(&b.range));
    // The weakest echo still detected at range r with probability 1 − 1/e: 10 % at the rated range.
    let floor = 0.1 / spec.range_at_10_percent_m.powi(2);
    let mut start = 0;
    let mut cluster = 0;
    for i in 1..=echoes.len() {
        if i < echoes.len() && echoes[i].range - echoes[i - 1].range < spec.merge_m {
            continue;
        }
        let group = &echoes[start..i];
        let strength: f64 = group.iter().map(|e| e.strength).sum();
        // The received energy falls as 1/r²; the merged echo's range is its energy's centroid.
        let energy: f64 = group.iter().map(|e| e.strength / e.range.powi(2)).sum();
        if energy > 0.0 {
            let range =
                group.iter().map(|e| e.strength / e.range.powi(2) * e.range).sum::<f64>() / energy;
            let s = energy / floor;
            if uniform(cluster) < 1.0 - (-s * s).exp() {
                let main = group
                    .iter()
                    .max_by(|a, b| a.strength.total_cmp(&b.strength))
                    .expect("a group has echoes");
                return Some(Return {
                    distance_m: range,
                    geom: main.hit.geom,
                    normal: main.hit.normal,
                    strength,
                });
            }
        }
        cluster += 1;
        start = i;
    }
    None
}
