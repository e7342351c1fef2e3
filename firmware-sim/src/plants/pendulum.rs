//! Inverted pendulum on a cart (paper section 5.1, after Wang, Tanaka and Griffin 1996).
//!
//! State `[theta, theta_dot]`: angle from upright (rad, positive either way as long as it is
//! consistent) and angular velocity (rad/s). Action `[F]`: force on the cart in [-50, 50] N.
//! The cart's own position is not modelled, as in the paper.
//!
//! Integrator: classical RK4 with 10 sub-steps of 0.01 s per 0.1 s control period. The
//! fastest time scale is the unstable mode of the linearisation, `w = sqrt(g / (4l/3 - a m l))
//! ≈ 4.16 rad/s`, so `w h ≈ 0.04` and RK4's local error is of order `(w h)^5 / 120 ≈ 1e-9`
//! relative: the simulated trajectory is the ODE's, not the integrator's. The force (with its
//! noise) is held for the whole period, so the right-hand side is smooth within a period and
//! RK4 keeps its full order. Euler at the same step would add an artificial energy drift of
//! order `w h` per step, which is the same size as the control effects we want to measure.

use super::{rk4, saturate, uniform_noise, Outcome, Plant, PlantError, PlantSpec, Termination};

/// Canonical name.
pub const NAME: &str = "pendulum";
/// Gravity (m/s^2).
pub const G: f64 = 9.8;
/// Pendulum mass (kg).
pub const MASS_POLE: f64 = 2.0;
/// Cart mass (kg).
pub const MASS_CART: f64 = 8.0;
/// Pendulum length (m).
pub const LENGTH: f64 = 0.5;
/// `a = 1 / (m + M)`.
pub const ALPHA: f64 = 1.0 / (MASS_POLE + MASS_CART);
/// Largest force magnitude the actuator can apply (N).
pub const MAX_FORCE: f64 = 50.0;
/// Default half-width of the uniform actuator noise (N), as in the paper.
pub const DEFAULT_NOISE: f64 = 10.0;
/// Control period (s).
pub const CONTROL_PERIOD: f64 = 0.1;
/// Internal integration sub-steps per control period.
pub const SUBSTEPS: usize = 10;
/// Discount factor.
pub const DISCOUNT: f64 = 0.95;
/// Reward of the step in which the pendulum falls past horizontal.
pub const FAIL_REWARD: f64 = -1000.0;
/// Half-width of the uniform start distribution of both theta and theta_dot.
pub const START_HALF_WIDTH: f64 = 0.2;
/// Evaluation length: 3000 steps, 5 minutes at 0.1 s.
pub const TEST_HORIZON: usize = 3000;
/// Max length of a random training episode; random policies fall long before.
pub const TRAINING_HORIZON: usize = 3000;

/// The inverted pendulum of section 5.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pendulum {
    noise: f64,
}

impl Default for Pendulum {
    /// The paper's setting: uniform noise in [-10, 10] N.
    fn default() -> Self {
        Pendulum {
            noise: DEFAULT_NOISE,
        }
    }
}

impl Pendulum {
    /// A pendulum whose actuator adds uniform noise in `[-noise, noise]` N to the chosen force.
    pub fn new(noise: f64) -> Result<Self, PlantError> {
        Ok(Pendulum {
            noise: super::check_noise(noise)?,
        })
    }

    /// Half-width of the actuator noise (N).
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// `[theta_dot, theta_ddot]` at `x = [theta, theta_dot]` under applied force `u`.
    pub fn derivative(x: &[f64; 2], u: f64) -> [f64; 2] {
        let (th, th_dot) = (x[0], x[1]);
        let (s, c) = th.sin_cos();
        // sin(2 theta) / 2 = sin(theta) cos(theta): one trigonometric call per evaluation.
        let num = G * s - ALPHA * MASS_POLE * LENGTH * th_dot * th_dot * s * c - ALPHA * c * u;
        let den = 4.0 * LENGTH / 3.0 - ALPHA * MASS_POLE * LENGTH * c * c;
        [th_dot, num / den]
    }

    /// Reward and termination for arriving at `next` after choosing force `chosen`.
    fn score(next: &[f64; 2], chosen: f64) -> Outcome {
        let half_pi = std::f64::consts::FRAC_PI_2;
        // Tested as "inside" so that a NaN angle counts as fallen, not as balanced.
        let upright = next[0].abs() <= half_pi;
        if !upright {
            return Outcome {
                reward: FAIL_REWARD,
                termination: Termination::Failed,
            };
        }
        let a = next[0] / half_pi;
        let f = chosen / MAX_FORCE;
        Outcome {
            reward: -(a * a + next[1] * next[1] + f * f),
            termination: Termination::Running,
        }
    }

    fn random_start(rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        use rand::Rng;
        out[0] = rng.random_range(-START_HALF_WIDTH..=START_HALF_WIDTH);
        out[1] = rng.random_range(-START_HALF_WIDTH..=START_HALF_WIDTH);
    }
}

impl Plant for Pendulum {
    fn spec(&self) -> PlantSpec {
        PlantSpec {
            name: NAME,
            state_names: &["theta", "theta_dot"],
            action_ranges: &[(-MAX_FORCE, MAX_FORCE)],
            control_period: CONTROL_PERIOD,
            discount: DISCOUNT,
            goal_task: false,
            test_horizon: TEST_HORIZON,
            training_horizon: TRAINING_HORIZON,
            mirror_symmetric: true,
        }
    }
    /// theta and theta_dot each uniform in [-0.2, 0.2]: the paper only says "a randomly
    /// perturbed state close to the equilibrium".
    fn training_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        Self::random_start(rng, out);
    }
    /// Same distribution as [`training_start`](Plant::training_start).
    fn test_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        Self::random_start(rng, out);
    }
    /// Draws one noise value per period (if the noise is non-zero). The reward charges the
    /// chosen force, not the noisy one, because the controller can only be blamed for its choice.
    fn step(
        &self,
        state: &[f64],
        action: &[f64],
        rng: &mut dyn rand::RngCore,
        next: &mut [f64],
    ) -> Outcome {
        let chosen = saturate(action[0], -MAX_FORCE, MAX_FORCE);
        let u = chosen + uniform_noise(rng, self.noise);
        let h = CONTROL_PERIOD / SUBSTEPS as f64;
        let x = rk4([state[0], state[1]], h, SUBSTEPS, |x| {
            Self::derivative(x, u)
        });
        next[..2].copy_from_slice(&x);
        Self::score(&x, chosen)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::FRAC_PI_2;

    fn quiet() -> Pendulum {
        Pendulum::new(0.0).unwrap()
    }

    /// Rolls out `steps` periods with a constant force.
    fn rollout(p: &Pendulum, x0: [f64; 2], force: f64, steps: usize) -> Vec<([f64; 2], Outcome)> {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut x = x0;
        (0..steps)
            .map(|_| {
                let mut n = [0.0; 2];
                let o = p.step(&x, &[force], &mut rng, &mut n);
                x = n;
                (n, o)
            })
            .collect()
    }

    #[test]
    fn small_angle_growth_matches_linearisation() {
        // Linearised about upright with u = 0: theta'' = w^2 theta, w^2 = g / (4l/3 - m l / (m + M)).
        let w = (9.8_f64 / (4.0 * 0.5 / 3.0 - 2.0 * 0.5 / 10.0)).sqrt();
        let th0 = 1e-7;
        for (k, (x, _)) in rollout(&quiet(), [th0, 0.0], 0.0, 10).iter().enumerate() {
            let t = 0.1 * (k + 1) as f64;
            let expect = th0 * (w * t).cosh();
            let expect_dot = th0 * w * (w * t).sinh();
            // RK4's growth factor per 0.01 s sub-step differs from e^{wh} by about 1e-9
            // relative, and nonlinear terms are ~theta^2 ~ 1e-11: allow 5e-9 per sub-step (the
            // velocity's early relative error is larger because sinh starts from 0).
            let tol = 5e-9 * (SUBSTEPS * (k + 1)) as f64;
            assert!(((x[0] - expect) / expect).abs() < tol, "step {k}: {x:?}");
            assert!(
                ((x[1] - expect_dot) / expect_dot).abs() < tol,
                "step {k}: {x:?}"
            );
        }
    }

    #[test]
    fn passive_energy_is_conserved() {
        // With u = 0 the reduced dynamics are Euler-Lagrange for L = I(th) th_dot^2 / 2 - g cos(th)
        // with I(th) = 4l/3 - a m l cos^2(th), so E = I th_dot^2 / 2 + g cos(th) is invariant.
        let energy = |x: &[f64; 2]| {
            let c = x[0].cos();
            0.5 * (4.0 * 0.5 / 3.0 - 0.1 * c * c) * x[1] * x[1] + 9.8 * c
        };
        let x0 = [0.3, -0.5];
        let e0 = energy(&x0);
        for (x, o) in rollout(&quiet(), x0, 0.0, 40) {
            if o.termination.is_terminal() {
                break;
            }
            assert!((energy(&x) - e0).abs() < 1e-6, "{x:?}");
        }
    }

    #[test]
    fn mirrored_start_gives_mirrored_trajectory() {
        let a = rollout(&quiet(), [0.05, 0.1], 7.0, 15);
        let b = rollout(&quiet(), [-0.05, -0.1], -7.0, 15);
        for ((xa, oa), (xb, ob)) in a.iter().zip(&b) {
            assert!((xa[0] + xb[0]).abs() < 1e-14 && (xa[1] + xb[1]).abs() < 1e-14);
            assert_eq!(oa.termination, ob.termination);
            assert!((oa.reward - ob.reward).abs() < 1e-12);
        }
    }

    #[test]
    fn passive_pendulum_falls_monotonically_and_fails_exactly_past_horizontal() {
        let traj = rollout(&quiet(), [0.01, 0.0], 0.0, 100);
        let mut prev = [0.01, 0.0];
        let mut failed_at = None;
        for (k, (x, o)) in traj.iter().enumerate() {
            assert!(x[0] > prev[0] && x[1] > prev[1], "not falling at step {k}");
            let fallen = x[0].abs() > FRAC_PI_2;
            assert_eq!(o.termination == Termination::Failed, fallen);
            if fallen {
                assert_eq!(o.reward, -1000.0);
                failed_at = Some(k);
                break;
            }
            let expect = -((2.0 * x[0] / std::f64::consts::PI).powi(2) + x[1] * x[1]);
            assert!((o.reward - expect).abs() < 1e-12);
            prev = *x;
        }
        // From 0.01 rad, cosh(4.16 t) reaches order 100 near t = 1.3 s.
        let k = failed_at.expect("passive pendulum should fall");
        assert!((8..25).contains(&k), "fell at step {k}");
    }

    #[test]
    fn reward_formula_and_boundary() {
        let o = Pendulum::score(&[0.4, -0.3], 20.0);
        let expect = -((0.8 / std::f64::consts::PI).powi(2) + 0.09 + 0.16);
        assert!((o.reward - expect).abs() < 1e-15);
        assert_eq!(o.termination, Termination::Running);
        let at = Pendulum::score(&[-FRAC_PI_2, 0.0], 0.0);
        assert_eq!(at.termination, Termination::Running);
        assert!((at.reward + 1.0).abs() < 1e-15);
        let past = Pendulum::score(&[-f64::from_bits(FRAC_PI_2.to_bits() + 1), 0.0], 0.0);
        assert_eq!(past.termination, Termination::Failed);
        assert_eq!(past.reward, -1000.0);
        assert_eq!(
            Pendulum::score(&[f64::NAN, 0.0], 0.0).termination,
            Termination::Failed
        );
    }

    #[test]
    fn reward_charges_chosen_not_noisy_force() {
        let p = Pendulum::new(10.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut n = [0.0; 2];
        let o = p.step(&[0.0, 0.0], &[50.0], &mut rng, &mut n);
        let expect = Pendulum::score(&n, 50.0);
        assert_eq!(o, expect);
        // Out-of-range requests are clamped before they are charged.
        let o = quiet().step(&[0.0, 0.0], &[500.0], &mut rng, &mut n);
        assert_eq!(o, Pendulum::score(&n, 50.0));
    }

    #[test]
    fn same_seed_same_trajectory_different_seed_differs() {
        let run = |seed: u64| {
            let p = Pendulum::default();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut x = [0.0; 2];
            p.training_start(&mut rng, &mut x);
            let mut bits = vec![x[0].to_bits(), x[1].to_bits()];
            for k in 0..30 {
                let mut n = [0.0; 2];
                let f = if k % 2 == 0 { 12.5 } else { -3.0 };
                let o = p.step(&x, &[f], &mut rng, &mut n);
                bits.extend([n[0].to_bits(), n[1].to_bits(), o.reward.to_bits()]);
                x = n;
            }
            bits
        };
        assert_eq!(run(42), run(42));
        assert_ne!(run(42), run(43));
    }

    #[test]
    fn starts_are_near_equilibrium() {
        let p = Pendulum::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..1000 {
            let mut x = [9.0; 2];
            p.test_start(&mut rng, &mut x);
            assert!(x.iter().all(|v| v.abs() <= 0.2));
        }
    }
}
