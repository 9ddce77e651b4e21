//! The Scout-mini's base: a twist command (v, ω) through the robot's speed and acceleration limits,
//! mapped to its four wheels as a skid steer. Skid-steer bases turn by scrubbing their tyres, so
//! the wheel speed difference a yaw rate needs is that of a wider, "effective" track
//! (track × `slip_factor`), and how much wider depends on the ground and the speed (2.5–3.5 on
//! the scenes' floors). The base therefore uses the kinematic mapping as a feed-forward and closes
//! a PI loop on the measured forward speed and yaw rate (wheel odometry and the gyro). Scrubbing
//! tyres stick and slip: the yaw rate chatters by about ±0.05 rad/s around its mean while turning,
//! with or without the loop, as on a real skid steer.
use nalgebra::Vector3;
use tracker::follow::Twist;

use crate::world::{RigidState, UgvParams};

/// Also the scenario's `[ugv.limits]` table (all four keys together).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DriveLimits {
    pub max_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub max_accel_mps2: f64,
    pub max_yaw_accel_radps2: f64,
}

impl Default for DriveLimits {
    /// AgileX Scout-mini: 3 m/s top speed; accelerations as its base controller ramps.
    fn default() -> Self {
        DriveLimits {
            max_speed_mps: 3.0,
            max_yaw_rate_radps: 2.5,
            max_accel_mps2: 1.5,
            max_yaw_accel_radps2: 4.0,
        }
    }
}

pub struct SkidSteer {
    params: UgvParams,
    limits: DriveLimits,
    slip_factor: f64,
    /// The command after the limits: what the base is trying to achieve now.
    current: Twist,
    /// Integrated speed and yaw-rate errors.
    integral: Twist,
}

/// PI gains of the base's twist loop (per second, on m/s and rad/s errors).
const KP_V: f64 = 0.3;
const KI_V: f64 = 2.0;
const KP_W: f64 = 0.3;
const KI_W: f64 = 3.0;
/// The chassis is held when driven at this speed or more, m/s...
const HELD_DRIVEN_MPS: f64 = 0.2;
/// ...and moving slower than this, m/s (from a stand it passes this within 0.05 s at the
/// base's acceleration limit, before it is driven at `HELD_DRIVEN_MPS`).
const HELD_MOVING_MPS: f64 = 0.05;

fn step_toward(x: f64, target: f64, max_step: f64) -> f64 {
    x + (target - x).clamp(-max_step, max_step)
}

impl SkidSteer {
    pub fn new(params: UgvParams, limits: DriveLimits, slip_factor: f64) -> Self {
        SkidSteer {
            params,
            limits,
            slip_factor,
            current: Twist::default(),
            integral: Twist::default(),
        }
    }

    /// Applies the limits to `cmd` for one step of `dt` and returns the wheel speeds (rad/s; fl,
    /// fr, rl, rr) together with the limited twist they aim for. `measured` is the twist the
    /// chassis has now.
    pub fn command(&mut self, cmd: Twist, measured: Twist, dt: f64) -> ([f64; 4], Twist) {
        let l = &self.limits;
        let v = cmd.v_mps.clamp(-l.max_speed_mps, l.max_speed_mps);
        let w = cmd.w_radps.clamp(-l.max_yaw_rate_radps, l.max_yaw_rate_radps);
        self.current.v_mps = step_toward(self.current.v_mps, v, l.max_accel_mps2 * dt);
        self.current.w_radps = step_toward(self.current.w_radps, w, l.max_yaw_accel_radps2 * dt);
        let (ev, ew) =
            (self.current.v_mps - measured.v_mps, self.current.w_radps - measured.w_radps);
        // Anti-windup: the integral may add at most the limits themselves, and the speed's is not
        // integrated while the chassis is held (driven, not moving): wound up against a parked
        // car it went on pushing back at full torque once commanded to stand, and the UGV could
        // neither turn nor creep away for a minute (docs/notes/2026-12-23-a-tracker-that-looks-near-its-prediction-the-wedged-base.md).
        let held =
            self.current.v_mps.abs() >= HELD_DRIVEN_MPS && measured.v_mps.abs() < HELD_MOVING_MPS;
        if !held {
            self.integral.v_mps = (self.integral.v_mps + ev * dt)
                .clamp(-l.max_speed_mps / KI_V, l.max_speed_mps / KI_V);
        }
        self.integral.w_radps = (self.integral.w_radps + ew * dt)
            .clamp(-l.max_yaw_rate_radps / KI_W, l.max_yaw_rate_radps / KI_W);
        let v = self.current.v_mps + KP_V * ev + KI_V * self.integral.v_mps;
        let w = self.current.w_radps + KP_W * ew + KI_W * self.integral.w_radps;
        let half = self.params.track_m * self.slip_factor / 2.0;
        let r = self.params.wheel_radius_m;
        let left = (v - w * half) / r;
        let right = (v + w * half) / r;
        ([left, right, left, right], self.current)
    }
}

/// The twist the chassis actually has: forward speed along its heading and yaw rate.
pub fn achieved_twist(s: &RigidState) -> Twist {
    let heading = s.q_world_body * Vector3::x();
    Twist { v_mps: s.v_world.dot(&heading), w_radps: (s.q_world_body * s.w_body).z }
}

/// One scripted command: the scenario's `[[ugv.twist]]`, held from `at_s` until the next.
#[derive(Clone, Copy, Debug, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TwistStep {
    pub at_s: f64,
    pub v_mps: f64,
    pub w_radps: f64,
}

/// A scripted twist profile: each step holds from its time until the next.
#[derive(Clone, Debug, Default)]
pub struct TwistProfile {
    pub steps: Vec<TwistStep>,
}

impl TwistProfile {
    pub fn at(&self, t: f64) -> Twist {
        self.steps
            .iter()
            .take_while(|s| s.at_s <= t)
            .last()
            .map_or(Twist::default(), |s| Twist { v_mps: s.v_mps, w_radps: s.w_radps })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> SkidSteer {
        SkidSteer::new(
            UgvParams { wheel_radius_m: 0.0875, track_m: 0.45, wheelbase_m: 0.46, mass_kg: 20.0 },
            DriveLimits::default(),
            1.0,
        )
    }

    #[test]
    fn a_base_held_against_what_it_backed_into_stands_once_told_to() {
        // Backed at 0.93 m/s into a parked car for a second (the chassis not moving), then told
        // to stand: the wheels stop. Wound up, they pushed back at full torque for good.
        let mut b = base();
        let dt = 0.002;
        for i in 0..1000 {
            let measured = if i < 250 {
                Twist { v_mps: -0.93 * (i as f64 / 250.0), w_radps: 0.0 }
            } else {
                Twist::default()
            };
            b.command(Twist { v_mps: -0.93, w_radps: 0.0 }, measured, dt);
        }
        let mut wheels = [0.0; 4];
        for _ in 0..500 {
            wheels = b.command(Twist::default(), Twist::default(), dt).0;
        }
        assert!(wheels.iter().all(|w| w.abs() * 0.0875 < 0.1), "wheels at {wheels:?} rad/s");
    }

    #[test]
    fn a_base_slowed_by_a_load_still_makes_up_its_speed() {
        // Driven at 1 m/s and held to 0.8 m/s (a slope, slip): the integral adds what is missing.
        let mut b = base();
        let mut wheels = [0.0; 4];
        for _ in 0..2000 {
            wheels = b
                .command(
                    Twist { v_mps: 1.0, w_radps: 0.0 },
                    Twist { v_mps: 0.8, w_radps: 0.0 },
                    0.002,
                )
                .0;
        }
        assert!(wheels[0] * 0.0875 > 1.5, "wheels at {wheels:?} rad/s");
    }
}
