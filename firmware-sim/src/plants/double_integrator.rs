//! Double integrator (paper section 5.2): a car on flat ground, `p' = v`, `v' = a`.
//!
//! State `[p, v]`: position and velocity. Action `[a]`: acceleration in [-1, 1].
//!
//! Integrator: none is needed. The acceleration is held constant over the 0.5 s period, and for
//! constant `a` the ODE's solution is the polynomial `p(t) = p + v t + a t^2 / 2`,
//! `v(t) = v + a t`; evaluating it at `t = dt` is exact up to floating-point rounding, which
//! no sub-stepping scheme could improve on.

use super::{saturate, uniform_noise, Outcome, Plant, PlantError, PlantSpec, Termination};

/// Canonical name.
pub const NAME: &str = "double-integrator";
/// Largest acceleration magnitude.
pub const MAX_ACCEL: f64 = 1.0;
/// Operating range of the position: the episode fails once `|p| > P_LIMIT`.
pub const P_LIMIT: f64 = 1.0;
/// Operating range of the velocity: the episode fails once `|v| > V_LIMIT`.
pub const V_LIMIT: f64 = 1.0;
/// Control period (s).
pub const CONTROL_PERIOD: f64 = 0.5;
/// Discount factor.
pub const DISCOUNT: f64 = 0.98;
/// Largest cost of one step inside the operating range: `p^2 + a^2 <= 1 + 1`.
pub const MAX_STEP_COST: f64 = P_LIMIT * P_LIMIT + MAX_ACCEL * MAX_ACCEL;
/// Reward of the step that leaves the operating range: `-MAX_STEP_COST / (1 - DISCOUNT)` = -100,
/// the discounted cost of paying the worst step cost forever. Leaving is therefore never better
/// than staying, so the learner cannot escape the task's cost by driving off the edge.
pub const FAIL_REWARD: f64 = -100.0;
/// Evaluation length in steps.
pub const TEST_HORIZON: usize = 200;
/// Max length of a random training episode.
pub const TRAINING_HORIZON: usize = 200;
/// Fixed test start: maximum allowed position, at rest.
pub const TEST_START: [f64; 2] = [1.0, 0.0];

/// The double integrator of section 5.2.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DoubleIntegrator {
    noise: f64,
}

impl DoubleIntegrator {
    /// A double integrator whose actuator adds uniform noise in `[-noise, noise]` to the chosen
    /// acceleration (the paper's has none: pass 0).
    pub fn new(noise: f64) -> Result<Self, PlantError> {
        Ok(DoubleIntegrator {
            noise: super::check_noise(noise)?,
        })
    }

    /// Half-width of the actuator noise.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// The state is judged after the step, like the pendulum's, so the position cost reflects
    /// the consequence of the action; the acceleration cost charges the chosen value.
    fn score(next: &[f64; 2], chosen: f64) -> Outcome {
        // Tested as "inside" so that a NaN state counts as outside the range.
        let inside = next[0].abs() <= P_LIMIT && next[1].abs() <= V_LIMIT;
        if !inside {
            return Outcome {
                reward: FAIL_REWARD,
                termination: Termination::Failed,
            };
        }
        Outcome {
            reward: -(next[0] * next[0] + chosen * chosen),
            termination: Termination::Running,
        }
    }
}

impl Plant for DoubleIntegrator {
    fn spec(&self) -> PlantSpec {
        PlantSpec {
            name: NAME,
            state_names: &["p", "v"],
            action_ranges: &[(-MAX_ACCEL, MAX_ACCEL)],
            control_period: CONTROL_PERIOD,
            discount: DISCOUNT,
            goal_task: false,
            test_horizon: TEST_HORIZON,
            training_horizon: TRAINING_HORIZON,
            mirror_symmetric: true,
        }
    }
    /// Uniform over the whole operating range `[-1, 1]^2`.
    fn training_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        use rand::Rng;
        out[0] = rng.random_range(-P_LIMIT..=P_LIMIT);
        out[1] = rng.random_range(-V_LIMIT..=V_LIMIT);
    }
    /// Always [`TEST_START`]; draws nothing.
    fn test_start(&self, _rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        out[..2].copy_from_slice(&TEST_START);
    }
    fn step(
        &self,
        state: &[f64],
        action: &[f64],
        rng: &mut dyn rand::RngCore,
        next: &mut [f64],
    ) -> Outcome {
        let chosen = saturate(action[0], -MAX_ACCEL, MAX_ACCEL);
        let a = chosen + uniform_noise(rng, self.noise);
        let dt = CONTROL_PERIOD;
        let x = [
            state[0] + state[1] * dt + 0.5 * a * dt * dt,
            state[1] + a * dt,
        ];
        next[..2].copy_from_slice(&x);
        Self::score(&x, chosen)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn step(x: [f64; 2], a: f64) -> ([f64; 2], Outcome) {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut n = [0.0; 2];
        let o = DoubleIntegrator::default().step(&x, &[a], &mut rng, &mut n);
        (n, o)
    }

    #[test]
    fn constant_acceleration_matches_closed_form() {
        let (p0, v0, a) = (-0.5, 0.2, 0.1);
        let mut x = [p0, v0];
        for k in 1..=4 {
            let (n, o) = step(x, a);
            assert_eq!(o.termination, Termination::Running);
            x = n;
            let t = 0.5 * k as f64;
            assert!((x[0] - (p0 + v0 * t + a * t * t / 2.0)).abs() < 1e-14);
            assert!((x[1] - (v0 + a * t)).abs() < 1e-14);
        }
        // After 2 s: p = -0.5 + 0.4 + 0.2, v = 0.4.
        assert!((x[0] - 0.1).abs() < 1e-14 && (x[1] - 0.4).abs() < 1e-14);
    }

    #[test]
    fn reward_inside_and_failure_just_outside() {
        // From (0.5, 1) with a = 0 the car lands exactly on p = 1: still inside.
        let (n, o) = step([0.5, 1.0], 0.0);
        assert_eq!(n, [1.0, 1.0]);
        assert_eq!(o.termination, Termination::Running);
        assert_eq!(o.reward, -1.0);
        // A hair more speed takes it past p = 1.
        let (_, o) = step([0.5, 1.0], 1e-9);
        assert_eq!(o.termination, Termination::Failed);
        assert_eq!(o.reward, -100.0);
        // Velocity limit: from (0, -1), braking to exactly -1 stays, pushing past fails.
        let (n, o) = step([0.0, -1.0], 0.0);
        assert_eq!(n, [-0.5, -1.0]);
        assert_eq!(o.termination, Termination::Running);
        assert_eq!(o.reward, -0.25);
        let (_, o) = step([0.0, -1.0], -1e-9);
        assert_eq!(o.reward, -100.0);
        assert_eq!(o.termination, Termination::Failed);
        // Reward charges the chosen acceleration: -(p^2 + a^2).
        let (n, o) = step([0.0, 0.0], 0.8);
        assert!((n[0] - 0.1).abs() < 1e-15);
        assert!((o.reward + (0.01 + 0.64)).abs() < 1e-15);
        assert!((FAIL_REWARD + MAX_STEP_COST / (1.0 - DISCOUNT)).abs() < 1e-9);
    }

    #[test]
    fn starts() {
        let p = DoubleIntegrator::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut x = [0.0; 2];
        p.test_start(&mut rng, &mut x);
        assert_eq!(x, [1.0, 0.0]);
        for _ in 0..1000 {
            p.training_start(&mut rng, &mut x);
            assert!(x[0].abs() <= 1.0 && x[1].abs() <= 1.0);
        }
    }

    #[test]
    fn noise_free_step_draws_nothing_and_noise_is_bounded() {
        use rand::RngCore;
        let mut a = ChaCha8Rng::seed_from_u64(9);
        let mut b = ChaCha8Rng::seed_from_u64(9);
        let mut n = [0.0; 2];
        DoubleIntegrator::default().step(&[0.0, 0.0], &[0.3], &mut a, &mut n);
        assert_eq!(a.next_u64(), b.next_u64());
        let noisy = DoubleIntegrator::new(0.2).unwrap();
        for _ in 0..200 {
            noisy.step(&[0.0, 0.0], &[0.0], &mut a, &mut n);
            // v = a_noisy * 0.5 with |a_noisy| <= 0.2.
            assert!(n[1].abs() <= 0.1 + 1e-15);
        }
    }
}
