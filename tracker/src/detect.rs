//! Perception, 2D: the detector interface every implementation (ground-truth oracle, learned
//! model) sits behind, and the confidence gate the paper applies to all of them.

/// An axis-aligned image box in pixels (u right, v down), corners inclusive of the object.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BBox {
    pub u0: f64,
    pub v0: f64,
    pub u1: f64,
    pub v1: f64,
}

impl BBox {
    pub fn center(&self) -> (f64, f64) {
        ((self.u0 + self.u1) / 2.0, (self.v0 + self.v1) / 2.0)
    }
    pub fn width(&self) -> f64 {
        self.u1 - self.u0
    }
    pub fn height(&self) -> f64 {
        self.v1 - self.v0
    }
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }
    pub fn iou(&self, o: &BBox) -> f64 {
        let inter = BBox {
            u0: self.u0.max(o.u0),
            v0: self.v0.max(o.v0),
            u1: self.u1.min(o.u1),
            v1: self.v1.min(o.v1),
        };
        let i = if inter.u1 > inter.u0 && inter.v1 > inter.v0 { inter.area() } else { 0.0 };
        let union = self.area() + o.area() - i;
        if union > 0.0 { i / union } else { 0.0 }
    }

    /// The box with its corners on a 1/256 px grid, on which the centre-and-size form of a
    /// ROS 2 detection (vision_msgs) converts back to the same corners exactly. Gated boxes are
    /// taken so, live or from a recording.
    pub fn on_grid(&self) -> BBox {
        let g = |x: f64| (x * 256.0).round() / 256.0;
        BBox { u0: g(self.u0), v0: g(self.v0), u1: g(self.u1), v1: g(self.v1) }
    }

    /// The corners from a centre and size, as vision_msgs carries a box.
    pub fn from_center_size(cu: f64, cv: f64, w: f64, h: f64) -> BBox {
        BBox { u0: cu - w / 2.0, v0: cv - h / 2.0, u1: cu + w / 2.0, v1: cv + h / 2.0 }
    }
}

/// Object classes of the paper's detector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Class {
    Uav,
    Ball,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    pub class: Class,
    pub confidence: f64,
    pub bbox: BBox,
}

/// A detector: an image in, boxes out. Rate and latency are the caller's schedule, in sim time.
pub trait Detector {
    fn detect(&mut self, image: &crate::sensors::ColorImage) -> Vec<Detection>;
}

/// The paper's gate: the UAV boxes above the threshold (paper 0.9, code 0.93), the most
/// confident first, their corners on the grid a recorded detection keeps exactly
/// (`BBox::on_grid`). The paper's tracker takes the first alone (`tracker.boxes`).
pub fn gate(detections: &[Detection], min_confidence: f64) -> Vec<Detection> {
    let mut kept: Vec<Detection> = detections
        .iter()
        .filter(|d| d.class == Class::Uav && d.confidence > min_confidence)
        .map(|d| Detection { bbox: d.bbox.on_grid(), ..*d })
        .collect();
    // Stable: boxes of equal confidence keep the detector's order.
    kept.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(class: Class, confidence: f64, u0: f64) -> Detection {
        Detection { class, confidence, bbox: BBox { u0, v0: 10.0, u1: u0 + 20.0, v1: 30.0 } }
    }

    #[test]
    fn the_gate_keeps_the_uavs_above_the_threshold_most_confident_first() {
        let d = [
            det(Class::Uav, 0.95, 0.0),
            det(Class::Ball, 0.99, 50.0),
            det(Class::Uav, 0.97, 100.0),
            det(Class::Uav, 0.5, 200.0),
        ];
        let u0: Vec<f64> = gate(&d, 0.93).iter().map(|d| d.bbox.u0).collect();
        assert_eq!(u0, [100.0, 0.0]);
        assert!(gate(&d, 0.98).is_empty(), "the ball does not count");
    }

    #[test]
    fn a_box_on_the_grid_survives_the_centre_and_size_form() {
        for b in [
            BBox { u0: 100.123456, v0: 7.77, u1: 333.3333, v1: 479.999 },
            BBox { u0: -3.1, v0: 0.0, u1: 639.9, v1: 12.5 },
        ] {
            let g = b.on_grid();
            let (cu, cv) = g.center();
            assert_eq!(BBox::from_center_size(cu, cv, g.width(), g.height()), g);
            assert!((g.u0 - b.u0).abs() <= 1.0 / 512.0 && g.on_grid() == g);
        }
        assert!(gate(&[], 0.9).is_empty());
    }

    #[test]
    fn iou_of_boxes() {
        let a = BBox { u0: 0.0, v0: 0.0, u1: 10.0, v1: 10.0 };
        let b = BBox { u0: 5.0, v0: 0.0, u1: 15.0, v1: 10.0 };
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(a.iou(&BBox { u0: 20.0, v0: 20.0, u1: 30.0, v1: 30.0 }), 0.0);
    }
}
