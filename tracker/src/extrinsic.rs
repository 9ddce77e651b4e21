//! The camera–LiDAR extrinsic file (TOML), as `tandem calibrate` writes it and the tracker reads
//! it: T_cam_lidar maps a LiDAR point into the camera's optical frame, p_cam = R·p_lidar + t.
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicFile {
    /// Rotation of T_cam_lidar as a unit quaternion (w, x, y, z).
    pub rotation_wxyz: [f64; 4],
    /// Translation of T_cam_lidar, metres.
    pub translation_m: [f64; 3],
}

impl ExtrinsicFile {
    pub fn of(t: &Isometry3<f64>) -> Self {
        let q = t.rotation;
        ExtrinsicFile {
            rotation_wxyz: [q.w, q.i, q.j, q.k],
            translation_m: t.translation.vector.into(),
        }
    }

    /// Reads and checks a file; the error names the file and what is wrong.
    pub fn load(path: &Path) -> Result<Isometry3<f64>, String> {
        let text = crate::file::read_text(path, "the extrinsic file", crate::file::TEXT_LIMIT)
            .map_err(|e| {
                format!("{}: {e}; expected the TOML that `tandem calibrate` writes", path.display())
            })?;
        let f: ExtrinsicFile = toml::from_str(&text).map_err(|e| format!("{}: not an extrinsic file (expected `rotation_wxyz = [w, x, y, z]` and `translation_m = [x, y, z]`): {e}", path.display()))?;
        f.isometry().map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn isometry(&self) -> Result<Isometry3<f64>, String> {
        let [w, x, y, z] = self.rotation_wxyz;
        let q = Quaternion::new(w, x, y, z);
        if !(self.rotation_wxyz.iter().chain(&self.translation_m).all(|v| v.is_finite())) {
            return Err("key `rotation_wxyz`/`translation_m`: expected finite numbers".into());
        }
        if (q.norm() - 1.0).abs() > 1e-3 {
            return Err(format!(
                "key `rotation_wxyz`: expected a unit quaternion, found norm {:.6}",
                q.norm()
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation_m)),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    pub fn to_toml(&self, comment: &str) -> String {
        let body = toml::to_string(self).expect("two arrays of numbers serialise");
        format!("{}{body}", comment.lines().map(|l| format!("# {l}\n")).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_bad_files() {
        let dir = std::env::temp_dir().join(format!("tandem-extrinsic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let t = Isometry3::from_parts(
            Translation3::new(0.029, 0.03, -0.006),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        );
        let good = dir.join("good.toml");
        std::fs::write(&good, ExtrinsicFile::of(&t).to_toml("test\nfile")).unwrap();
        let back = ExtrinsicFile::load(&good).unwrap();
        assert!(
            (back.translation.vector - t.translation.vector).norm() < 1e-12
                && back.rotation.angle_to(&t.rotation) < 1e-12
        );
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "rotation_wxyz = [1, 1, 0, 0]\ntranslation_m = [0, 0, 0]\n").unwrap();
        assert!(ExtrinsicFile::load(&bad).unwrap_err().contains("unit quaternion"));
        std::fs::write(&bad, "translation_m = [0, 0, 0]\n").unwrap();
        assert!(ExtrinsicFile::load(&bad).unwrap_err().contains("bad.toml: not an extrinsic file"));
        assert!(ExtrinsicFile::load(&dir.join("missing.toml")).unwrap_err().contains("not found"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
