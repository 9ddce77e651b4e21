//! Boxes on their way to the tracker, live or from a bag: each waits until its latency is up,
//! then goes to the tracker with the depth image of its image's instant (never made in LiDAR-only
//! mode, which reads none) and is counted by the scorer. `tandem run` and `tandem track` both
//! deliver through it, so a bag replays the live loop's delivery.
use std::collections::VecDeque;

use tracker::detect::BBox;
use tracker::fusion::{Fusion, Mode};
use tracker::sensors::DepthImage;

use crate::error::Result;
use crate::scorer::TrackerScorer;

/// A box (or what will give it) due at `at`, of the image stamped `image_stamp_s`.
pub struct Due<T> {
    /// When it is due, on the caller's clock (sim seconds live, log nanoseconds from a bag).
    pub at: f64,
    pub image_stamp_s: f64,
    pub item: T,
}

pub struct BoxDelivery<T> {
    queue: VecDeque<Due<T>>,
    /// Whether the tracker reads depth images (not in LiDAR-only mode).
    reads_depth: bool,
    /// Images whose boxes were handed to the tracker.
    pub delivered: u64,
    /// Images whose boxes were dropped for want of a depth image.
    pub without_depth: u64,
}

impl<T> BoxDelivery<T> {
    pub fn new(mode: Mode) -> Self {
        BoxDelivery {
            queue: VecDeque::new(),
            reads_depth: mode != Mode::LidarOnly,
            delivered: 0,
            without_depth: 0,
        }
    }

    /// Queues what gives a box at `at`; times must not decrease.
    pub fn schedule(&mut self, at: f64, image_stamp_s: f64, item: T) {
        self.queue.push_back(Due { at, image_stamp_s, item });
    }

    /// The next queued box due by `now`, taken off the queue.
    pub fn next_due(&mut self, now: f64) -> Option<Due<T>> {
        self.queue.pop_front_if(|d| d.at <= now)
    }

    /// Hands an image's gated boxes to the tracker with the depth image `depth` makes for them
    /// (not asked for when the tracker reads none) and counts the image; boxes for which `depth`
    /// has none are dropped.
    pub fn hand_over(
        &mut self,
        fusion: &mut Fusion,
        scorer: &mut TrackerScorer,
        boxes: &[BBox],
        image_stamp_s: f64,
        depth: impl FnOnce() -> Result<Option<DepthImage>>,
    ) -> Result<()> {
        let depth = if self.reads_depth {
            let Some(d) = depth()? else {
                self.without_depth += 1;
                return Ok(());
            };
            Some(d)
        } else {
            None
        };
        fusion.on_boxes(boxes, image_stamp_s, depth);
        scorer.detection();
        self.delivered += 1;
        Ok(())
    }
}
