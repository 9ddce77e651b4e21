//! Vehicle control (paper §4.5, the authors' scout_ros): the drone's estimate in the world frame
//! is the UGV's waypoint, and a PID on (distance, yaw) errors drives it there, keeping a stand-off
//! distance: stop inside the stop radius, turn in place when the bearing error is large.
use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};

use crate::avoid::{AvoidConfig, Avoidance};
use crate::sensors::CameraIntrinsics;

/// A planar velocity command for a differential or skid-steer base (ROS `cmd_vel`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Twist {
    /// Forward speed, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s (counter-clockwise positive).
    pub w_radps: f64,
}

/// The follower's gains and limits: the scenario's `[follow]`. Defaults: the authors' scout_ros.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FollowConfig {
    /// P gain on the distance error, 1/s (default 0.8).
    pub kp_distance: f64,
    /// I gain on the distance error, 1/s² (default 0.2).
    pub ki_distance: f64,
    /// P gain on the bearing error, 1/s (default 1.0).
    pub kp_yaw: f64,
    /// I gain on the bearing error, 1/s² (default 0).
    pub ki_yaw: f64,
    /// Distance kept to the drone, m (default 0, the authors' code; the paper finds 5–7 m best).
    pub standoff_m: f64,
    /// No forward motion while the distance error is inside this, m (default 0.2).
    pub stop_radius_m: f64,
    /// Turn in place while the bearing error exceeds this, degrees (default 36 = 0.2π).
    pub turn_in_place_deg: f64,
    /// Forward speed limit, m/s (default 0.3).
    pub max_speed_mps: f64,
    /// Yaw-rate limit, rad/s (default 1.0).
    pub max_yaw_rate_radps: f64,
    /// With the track lost, once the UGV stands where the drone was last estimated and faces
    /// it, it turns in place at this rate, the way it last turned after the drone, until the
    /// detector finds it again, rad/s (default 0.5; 0: wait there, as the authors' code, which
    /// never finds a drone that left the view).
    pub search_yaw_rate_radps: f64,
    /// Keep the drone inside the image's top edge (beyond the paper; default true): the stand-off
    /// is lengthened to the distance at which the drone, at its estimated height above the
    /// camera, sits `view_margin_deg` below that edge. A ground robot's fixed camera cannot look
    /// up: a drone flying higher than the stand-off allows leaves the view, and the search, which
    /// keeps the stand-off too, cannot find it again from beneath it (measured: stress flights
    /// locked only while in view, 15 % and 45 %, docs/notes/2026-12-21-a-late-boxs-bearing-known-as-an-angle.md).
    pub keep_in_view: bool,
    /// How far below the image's top edge the drone is kept, degrees (default 3: the airframe's
    /// half-height at 3 m, and the estimate's error).
    pub view_margin_deg: f64,
    /// Obstacle avoidance on the LiDAR's returns (beyond the paper; `crate::avoid`).
    pub avoid: AvoidConfig,
}

impl Default for FollowConfig {
    /// The authors' scout_ros values.
    fn default() -> Self {
        FollowConfig {
            kp_distance: 0.8,
            ki_distance: 0.2,
            kp_yaw: 1.0,
            ki_yaw: 0.0,
            standoff_m: 0.0,
            stop_radius_m: 0.2,
            turn_in_place_deg: 36.0,
            max_speed_mps: 0.3,
            max_yaw_rate_radps: 1.0,
            search_yaw_rate_radps: 0.5,
            keep_in_view: true,
            view_margin_deg: 3.0,
            avoid: AvoidConfig::default(),
        }
    }
}

impl FollowConfig {
    /// The first value out of range, as (key within `[follow]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (v, key) in [
            (self.max_speed_mps, "max_speed_mps"),
            (self.max_yaw_rate_radps, "max_yaw_rate_radps"),
            (self.stop_radius_m, "stop_radius_m"),
            (self.turn_in_place_deg, "turn_in_place_deg"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("expected a positive number, found {v}")));
            }
        }
        for (v, key) in [
            (self.kp_distance, "kp_distance"),
            (self.ki_distance, "ki_distance"),
            (self.kp_yaw, "kp_yaw"),
            (self.ki_yaw, "ki_yaw"),
            (self.standoff_m, "standoff_m"),
            (self.view_margin_deg, "view_margin_deg"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((key, format!("expected a non-negative number, found {v}")));
            }
        }
        if !(self.search_yaw_rate_radps >= 0.0
            && self.search_yaw_rate_radps <= self.max_yaw_rate_radps)
        {
            return Err((
                "search_yaw_rate_radps",
                format!(
                    "expected 0 to max_yaw_rate_radps ({}), found {}",
                    self.max_yaw_rate_radps, self.search_yaw_rate_radps
                ),
            ));
        }
        self.avoid.validate()
    }
}

/// A planar pose: position and heading (rad) in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    pub p: Vector2<f64>,
    pub yaw: f64,
}

pub struct Follower {
    pub cfg: FollowConfig,
    avoidance: Avoidance,
    integral_distance: f64,
    integral_yaw: f64,
    /// Where the drone was last estimated: the waypoint while the track is lost.
    last_waypoint: Option<Vector2<f64>>,
    /// The sign of the last turn made after the drone: the way to search.
    last_turn: f64,
    /// Turning in place to find the lost drone, until it is found.
    searching: bool,
    /// The stand-off that keeps the drone in the image at its last estimated height, m (0: none).
    view_standoff_m: f64,
}

/// The elevation of the image's top edge (its centre column) above the horizontal, rad, for a
/// camera whose attitude in a z-up world is `r_world_cam` (camera x right, y down, z forward).
pub fn top_of_view_rad(k: &CameraIntrinsics, r_world_cam: &UnitQuaternion<f64>) -> f64 {
    let ray = r_world_cam * Vector3::new(0.0, -k.cy / k.fy, 1.0);
    (ray.z / ray.norm()).asin()
}

/// An angle wrapped to [−π, π), rad.
pub fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl Follower {
    /// `base_accel_mps2`: the base's own acceleration limit, m/s² (`Avoidance::new`).
    pub fn new(cfg: FollowConfig, base_accel_mps2: f64) -> Self {
        let avoidance = Avoidance::new(cfg.avoid.clone(), base_accel_mps2);
        Follower {
            cfg,
            avoidance,
            integral_distance: 0.0,
            integral_yaw: 0.0,
            last_waypoint: None,
            last_turn: 1.0,
            searching: false,
            view_standoff_m: 0.0,
        }
    }

    /// The drone's estimated height above the camera, m, and the image's top edge's elevation,
    /// rad (`top_of_view_rad`), at the latest estimate: the stand-off is lengthened so that the
    /// drone stays `view_margin_deg` below that edge (`keep_in_view`), and kept while the track
    /// is lost, so that the search backs off from beneath a drone that climbed out of the view.
    pub fn observe_height(&mut self, above_camera_m: f64, top_of_view_rad: f64) {
        let limit = top_of_view_rad - self.cfg.view_margin_deg.to_radians();
        self.view_standoff_m = if self.cfg.keep_in_view && above_camera_m > 0.0 && limit > 0.0 {
            above_camera_m / limit.tan()
        } else {
            0.0
        };
    }

    /// The distance kept to the drone now, m: `standoff_m`, or farther to keep it in view.
    pub fn standoff_m(&self) -> f64 {
        self.cfg.standoff_m.max(self.view_standoff_m)
    }

    /// A LiDAR frame at time t, for the obstacle avoidance: `points` in the UGV's levelled body
    /// frame (x forward, z up from the ground under it), the drone estimated at `drone`.
    pub fn observe(
        &mut self,
        t: f64,
        ugv: &Pose2,
        points: impl Iterator<Item = Point3<f64>>,
        drone: Option<Vector2<f64>>,
    ) {
        self.avoidance.observe(t, ugv, points, drone);
    }

    /// The twist while a new track awaits the box that confirms it (`Estimate::tentative`): none.
    /// Turning on to search would carry the candidate out of the view before its second box.
    pub fn hold(&mut self) -> Twist {
        self.avoidance.commanded(&Twist::default());
        Twist::default()
    }

    /// The twist toward the drone's estimate. Without one (the track lost): toward where it was
    /// last estimated, so that a drone that left the view is looked for where it left, then,
    /// there (or as near as the stand-off and the obstacles let it go), turning in place the way
    /// the UGV last turned after it until it is found; before any estimate, standing still.
    pub fn step(&mut self, estimate: Option<Vector2<f64>>, ugv: &Pose2, dt: f64) -> Twist {
        let mut t = self.twist(estimate, ugv, dt);
        if t.v_mps == 0.0 && t.w_radps.abs() >= crate::avoid::CREEP_TURN_RADPS {
            t.v_mps = self.avoidance.turn_creep(ugv);
        }
        self.avoidance.commanded(&t);
        t
    }

    fn twist(&mut self, estimate: Option<Vector2<f64>>, ugv: &Pose2, dt: f64) -> Twist {
        if let Some(w) = estimate {
            self.last_waypoint = Some(w);
            self.searching = false;
            let t = self.command(&w, ugv, dt);
            if t.w_radps != 0.0 {
                self.last_turn = t.w_radps.signum();
            }
            return t;
        }
        let Some(w) = self.last_waypoint else { return Twist::default() };
        let search = self.cfg.search_yaw_rate_radps;
        if !self.searching {
            let t = self.command(&w, ugv, dt);
            // There, or as near as it may go, and facing it: search from now on. Latched, so
            // that the turn toward the waypoint and the search's turn do not hold each other.
            self.searching = search > 0.0 && t.v_mps == 0.0 && t.w_radps.abs() < search;
            if !self.searching {
                return t;
            }
        }
        Twist { v_mps: 0.0, w_radps: self.last_turn * search }
    }

    /// The twist toward `waypoint` (world xy) from `ugv`, after `dt` seconds since the last call,
    /// round the obstacles seen (`crate::avoid`).
    pub fn command(&mut self, waypoint: &Vector2<f64>, ugv: &Pose2, dt: f64) -> Twist {
        let standoff = self.standoff_m();
        let c = &self.cfg;
        let to = waypoint - ugv.p;
        let e_d = to.norm() - standoff;
        let bearing = to.y.atan2(to.x);
        // Closing in, round what is in the way; boxed in, stand. Within the lookahead of the
        // stand-off, a detour is not worth turning the fixed camera off the drone (against a
        // parked car, 0.4 m from it, the UGV turned 1 rad away and lost the drone): it stands.
        // Standing, it faces the drone.
        let heading = if e_d > c.stop_radius_m {
            self.avoidance.heading(ugv, bearing)
        } else {
            Some(bearing)
        };
        let heading = heading.filter(|h| *h == bearing || e_d > self.avoidance.cfg.lookahead_m);
        let stand = heading.is_none();
        let heading = heading.unwrap_or(bearing);
        let max_speed = if heading == bearing {
            c.max_speed_mps
        } else {
            c.max_speed_mps.min(self.avoidance.cfg.speed_mps)
        };
        let e_yaw = wrap(heading - ugv.yaw);
        let drive = !stand
            && e_d.abs() > c.stop_radius_m
            && e_yaw.abs() <= c.turn_in_place_deg.to_radians();
        // The integrals only run while their term acts, so they do not wind up at a stop.
        if drive {
            self.integral_distance =
                (self.integral_distance + e_d * dt).clamp(-c.max_speed_mps, c.max_speed_mps);
        } else {
            self.integral_distance = 0.0;
        }
        self.integral_yaw =
            (self.integral_yaw + e_yaw * dt).clamp(-c.max_yaw_rate_radps, c.max_yaw_rate_radps);
        let mut v = if drive {
            (c.kp_distance * e_d + c.ki_distance * self.integral_distance)
                .clamp(-c.max_speed_mps, max_speed)
        } else {
            0.0
        };
        if v < 0.0 && !self.avoidance.clear_behind(ugv) {
            v = 0.0;
        }
        let w = (c.kp_yaw * e_yaw + c.ki_yaw * self.integral_yaw)
            .clamp(-c.max_yaw_rate_radps, c.max_yaw_rate_radps);
        Twist { v_mps: v, w_radps: w }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The simulated Scout-mini's acceleration limit, m/s².
    const SCOUT_ACCEL: f64 = 1.5;

    fn at(x: f64, y: f64, yaw: f64) -> Pose2 {
        Pose2 { p: Vector2::new(x, y), yaw }
    }

    #[test]
    fn drives_at_the_limit_toward_a_far_target_in_front() {
        let mut f = Follower::new(FollowConfig::default(), SCOUT_ACCEL);
        let t = f.command(&Vector2::new(5.0, 0.1), &at(0.0, 0.0, 0.0), 0.02);
        assert_eq!(t.v_mps, 0.3);
        assert!(t.w_radps > 0.0 && t.w_radps < 0.05);
    }

    #[test]
    fn turns_in_place_when_the_target_is_behind_and_stops_at_the_standoff() {
        let mut f = Follower::new(
            FollowConfig { standoff_m: 5.0, max_speed_mps: 1.0, ..Default::default() },
            SCOUT_ACCEL,
        );
        let t = f.command(&Vector2::new(-4.0, 1.0), &at(0.0, 0.0, 0.0), 0.02);
        assert_eq!(t.v_mps, 0.0);
        assert!(t.w_radps.abs() == 1.0, "full yaw rate toward the target: {t:?}");
        let t = f.command(&Vector2::new(5.1, 0.0), &at(0.0, 0.0, 0.0), 0.02);
        assert_eq!(t.v_mps, 0.0, "inside the stop radius of the stand-off");
        let t = f.command(&Vector2::new(3.0, 0.0), &at(0.0, 0.0, 0.0), 0.02);
        assert!(t.v_mps < 0.0, "too close: back off");
        let mut seen_only = Follower::new(
            FollowConfig {
                standoff_m: 5.0,
                avoid: AvoidConfig { back_unseen: false, ..Default::default() },
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let t = seen_only.command(&Vector2::new(3.0, 0.0), &at(0.0, 0.0, 0.0), 0.02);
        assert_eq!(
            t.v_mps, 0.0,
            "too close, but backing only over ground seen, and none was: stay"
        );
    }

    #[test]
    fn a_lost_track_is_followed_to_where_it_was_last_estimated() {
        let mut f =
            Follower::new(FollowConfig { standoff_m: 2.0, ..Default::default() }, SCOUT_ACCEL);
        assert_eq!(
            f.step(None, &at(0.0, 0.0, 0.0), 0.02),
            Twist::default(),
            "nothing seen yet: stand still"
        );
        let seen = f.step(Some(Vector2::new(5.0, 1.0)), &at(0.0, 0.0, 0.0), 0.02);
        let lost = f.step(None, &at(0.0, 0.0, 0.0), 0.02);
        assert!(
            lost.v_mps > 0.0 && lost.w_radps > 0.0 && (lost.v_mps - seen.v_mps).abs() < 0.01,
            "{seen:?} then {lost:?}"
        );
        // There, facing it, and still nothing: turn the way it last turned after the drone.
        let there = f.step(None, &at(3.0, 1.0, 0.0), 0.02);
        assert_eq!(there, Twist { v_mps: 0.0, w_radps: 0.5 });
        let mut wait = Follower::new(
            FollowConfig { standoff_m: 2.0, search_yaw_rate_radps: 0.0, ..Default::default() },
            SCOUT_ACCEL,
        );
        wait.step(Some(Vector2::new(5.0, 1.0)), &at(0.0, 0.0, 0.0), 0.02);
        assert_eq!(wait.step(None, &at(3.0, 1.0, 0.0), 0.02).v_mps, 0.0);
        assert!(
            wait.step(None, &at(3.0, 1.0, 0.0), 0.02).w_radps.abs() < 1e-9,
            "search off: it waits there"
        );
    }

    /// A drone 2 m above a level camera whose image reaches 21.6° up: at the 3 m stand-off it is
    /// above the view (33.7°), so the UGV backs off to where it sits 3° below the edge (6.0 m),
    /// and stays there while the track is lost; with `keep_in_view` off it stands at 3 m.
    #[test]
    fn a_drone_above_the_view_at_the_standoff_is_followed_from_farther() {
        let k = CameraIntrinsics::D435I_640X480;
        // The camera looks along the world's x: its z forward, its y down.
        let level =
            UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
        let top = top_of_view_rad(&k, &level);
        assert!(
            (top - (k.cy / k.fy).atan()).abs() < 1e-12,
            "a level camera's top edge: {}",
            top.to_degrees()
        );
        let pitched = level * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -0.1);
        assert!(
            (top_of_view_rad(&k, &pitched) - (top - 0.1)).abs() < 1e-9,
            "pitched down 0.1 rad, the edge is lower by as much"
        );
        let mut f =
            Follower::new(FollowConfig { standoff_m: 3.0, ..Default::default() }, SCOUT_ACCEL);
        f.observe_height(2.0, top);
        let expected = 2.0 / (top - 3f64.to_radians()).tan();
        assert!(
            (f.standoff_m() - expected).abs() < 1e-12 && (expected - 6.0).abs() < 0.1,
            "{} m",
            f.standoff_m()
        );
        assert!(
            f.step(Some(Vector2::new(3.5, 0.0)), &at(0.0, 0.0, 0.0), 0.02).v_mps < 0.0,
            "3.5 m from it: back off"
        );
        assert!(
            f.step(None, &at(0.0, 0.0, 0.0), 0.02).v_mps < 0.0,
            "lost: still backing off from beneath it"
        );
        f.observe_height(0.5, top);
        assert_eq!(f.standoff_m(), 3.0, "a drone low enough is seen from the stand-off");
        let mut paper = Follower::new(
            FollowConfig { standoff_m: 3.0, keep_in_view: false, ..Default::default() },
            SCOUT_ACCEL,
        );
        paper.observe_height(2.0, top);
        assert_eq!(paper.standoff_m(), 3.0);
        assert!(
            paper.step(Some(Vector2::new(3.5, 0.0)), &at(0.0, 0.0, 0.0), 0.02).v_mps > 0.0,
            "the fixed stand-off closes in"
        );
    }

    #[test]
    fn closes_on_a_target_in_simulation() {
        // A unicycle following a fixed waypoint ends at the stand-off, facing it.
        let mut f = Follower::new(
            FollowConfig { standoff_m: 2.0, max_speed_mps: 1.0, ..Default::default() },
            SCOUT_ACCEL,
        );
        let mut ugv = at(0.0, 0.0, 2.5);
        let goal = Vector2::new(6.0, 3.0);
        for _ in 0..3000 {
            let t = f.command(&goal, &ugv, 0.02);
            ugv.yaw += t.w_radps * 0.02;
            ugv.p += Vector2::new(ugv.yaw.cos(), ugv.yaw.sin()) * t.v_mps * 0.02;
        }
        assert!(
            ((goal - ugv.p).norm() - 2.0).abs() < 0.25,
            "ended {:.2} m away",
            (goal - ugv.p).norm()
        );
        let bearing = wrap((goal - ugv.p).y.atan2((goal - ugv.p).x) - ugv.yaw);
        assert!(bearing.abs() < 0.05);
    }
}
