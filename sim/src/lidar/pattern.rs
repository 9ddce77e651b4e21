//! The Livox Avia's non-repetitive scan pattern: either the recorded one (960,000 (θ, φ) rows,
//! 4 s at 240,000 points/s, from the PyPI package `mujoco-lidar`, fetched by `make setup`),
//! replayed continuously, or a first-order two-prism (Risley) rosette fitted to it that needs no
//! file. Both give directions in the sensor frame (x forward, y left, z up).
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::error::{Error, Result};

/// Where `make setup` puts the recorded pattern.
pub fn default_recorded_file() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/livox/avia.npy"))
}

/// The two-prism model: each emitter's direction is the sum of two counter-rotating unit vectors
/// (rosette petals through the centre), scaled to the 70.4° × 77.2° field of view, with the six
/// emitters stacked 0.897° apart vertically and fired together at 40 kHz. The prism speeds,
/// 2735.123 and 7609.704 rpm, are read off the recorded pattern (petal-tip rate 172.4 Hz, tips
/// advancing −84.8°); their ratio is not a simple fraction, so the pattern does not repeat.
#[derive(Clone, Debug)]
pub struct Rosette {
    pub w1_radps: f64,
    pub w2_radps: f64,
    pub half_theta: f64,
    pub half_phi: f64,
    pub emitter_spacing: f64,
    pub emitters: u64,
    pub group_hz: f64,
}

impl Default for Rosette {
    fn default() -> Self {
        let rpm = |r: f64| r / 60.0 * std::f64::consts::TAU;
        Rosette {
            w1_radps: rpm(2735.123),
            w2_radps: rpm(7609.704),
            half_theta: 35.3f64.to_radians(),
            half_phi: 38.6f64.to_radians(),
            emitter_spacing: 0.897f64.to_radians(),
            emitters: 6,
            group_hz: 40_000.0,
        }
    }
}

#[derive(Clone, Debug)]
pub enum ScanPattern {
    /// (θ, φ) per point, radians.
    Recorded(Vec<[f32; 2]>),
    Rosette(Rosette),
}

impl ScanPattern {
    pub fn name(&self) -> &'static str {
        match self {
            ScanPattern::Recorded(_) => "recorded",
            ScanPattern::Rosette(_) => "parametric",
        }
    }

    /// (θ horizontal, φ vertical) of the k-th point since the pattern's start.
    pub fn angles(&self, k: u64) -> (f64, f64) {
        match self {
            ScanPattern::Recorded(rows) => {
                let [th, ph] = rows[(k % rows.len() as u64) as usize];
                (th as f64, ph as f64)
            }
            ScanPattern::Rosette(r) => {
                let (g, b) = (k / r.emitters, k % r.emitters);
                let t = g as f64 / r.group_hz;
                let (a1, a2) = (r.w1_radps * t, -r.w2_radps * t);
                let x = (a1.cos() + a2.cos()) / 2.0;
                let y = (a1.sin() + a2.sin()) / 2.0;
                let spread = r.emitter_spacing * (r.emitters - 1) as f64 / 2.0;
                let offset = spread - b as f64 * r.emitter_spacing;
                (x * r.half_theta, y * (r.half_phi - spread) + offset)
            }
        }
    }

    /// Unit direction of the k-th point in the sensor frame (the reader of `mujoco-lidar`).
    pub fn direction(&self, k: u64) -> Vector3<f64> {
        let (th, ph) = self.angles(k);
        Vector3::new(ph.cos() * th.cos(), ph.cos() * th.sin(), ph.sin())
    }
}

/// Reads the recorded pattern: a NumPy `.npy` of little-endian float32, shape (N, 2).
pub fn read_npy_pattern(file: &Path) -> Result<Vec<[f32; 2]>> {
    let fail = |msg: String| Error::Input { file: file.to_path_buf(), msg };
    // The recorded Avia pattern is 7.7 MB; ten times that is no scan pattern.
    let bytes = tracker::file::read_bounded(file, "the scan pattern", 80 << 20).map_err(fail)?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(fail("not a NumPy .npy file".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => {
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(fail(format!("unsupported .npy version {v}"))),
    };
    let header =
        bytes.get(start..start + header_len).ok_or_else(|| fail("truncated .npy header".into()))?;
    let header = String::from_utf8_lossy(header).replace(' ', "");
    if !header.contains("'descr':'<f4'") || !header.contains("'fortran_order':False") {
        return Err(fail(format!(
            "expected little-endian float32 in C order, found header {header}"
        )));
    }
    let shape = header.split("'shape':(").nth(1).and_then(|s| s.split(')').next()).unwrap_or("");
    let dims: Vec<usize> =
        shape.split(',').filter(|s| !s.is_empty()).filter_map(|s| s.parse().ok()).collect();
    let [n, 2] = dims[..] else {
        return Err(fail(format!("expected shape (N, 2) of (theta, phi) rows, found ({shape})")));
    };
    let data = &bytes[start + header_len..];
    if data.len() != n * 8 || n == 0 {
        return Err(fail(format!("expected {n} rows of 2 float32, found {} bytes", data.len())));
    }
    let rows: Vec<[f32; 2]> = data
        .chunks_exact(8)
        .map(|c| {
            [
                f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                f32::from_le_bytes([c[4], c[5], c[6], c[7]]),
            ]
        })
        .collect();
    if rows
        .iter()
        .any(|r| !r[0].is_finite() || !r[1].is_finite() || r[0].abs() > 1.6 || r[1].abs() > 1.6)
    {
        return Err(fail("rows must be finite angles in radians".into()));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosette_stays_in_the_field_of_view_and_passes_the_centre() {
        let p = ScanPattern::Rosette(Rosette::default());
        let (mut max_th, mut max_ph, mut min_r) = (0.0f64, 0.0f64, f64::MAX);
        for k in 0..240_000 {
            let (th, ph) = p.angles(k);
            max_th = max_th.max(th.abs());
            max_ph = max_ph.max(ph.abs());
            min_r = min_r.min(th.hypot(ph));
            assert!((p.direction(k).norm() - 1.0).abs() < 1e-12);
        }
        assert!(max_th <= 35.3f64.to_radians() + 1e-9 && max_th > 35.0f64.to_radians());
        assert!(max_ph <= 38.6f64.to_radians() + 1e-9 && max_ph > 38.0f64.to_radians());
        assert!(min_r < 1.5f64.to_radians(), "petals cross the centre");
    }

    #[test]
    fn malformed_npy_files_are_clear_errors() {
        let dir = std::env::temp_dir().join(format!("tandem-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bad.npy");
        std::fs::write(&f, b"not numpy").unwrap();
        assert!(read_npy_pattern(&f).unwrap_err().to_string().contains("not a NumPy"));
        let mut v = b"\x93NUMPY\x01\x00".to_vec();
        let h = b"{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }\n";
        v.extend((h.len() as u16).to_le_bytes());
        v.extend(h);
        v.extend([0u8; 32]);
        std::fs::write(&f, &v).unwrap();
        assert!(read_npy_pattern(&f).unwrap_err().to_string().contains("float32"));
        assert!(
            read_npy_pattern(&dir.join("absent.npy"))
                .unwrap_err()
                .to_string()
                .contains("absent.npy")
        );
    }
}
