//! Car on the hill (paper section 5.3; dynamics from Ernst, Geurts and Wehenkel 2005,
//! "Tree-based batch mode reinforcement learning", appendix).
//!
//! State `[p, v]`: horizontal position and velocity. Action `[u]`: thrust in [-4, 4]. The
//! car is underpowered: it must first back up the left slope to gain momentum for the steep
//! right hill. The hill is `H(p) = p^2 + p` for `p < 0` and `p / sqrt(1 + 5 p^2)` otherwise.
//!
//! Integrator: classical RK4 with a 0.001 s sub-step (100 sub-steps per 0.1 s period, 500
//! per 0.5 s). Ernst et al. used Euler at 0.001 s; RK4 at the same step converges to the same
//! ODE with an error many orders of magnitude smaller, so our trajectories stay within Euler's
//! own O(h) discretisation error of theirs while being essentially the exact ODE's. The fine
//! step is not enough on its own: the hill's curvature jumps at `p = 0` (from 2 to 0), so the
//! acceleration jumps by about `v^2` there and any fixed-step scheme makes a velocity error of
//! order `v^2 h` in the sub-step that straddles the kink (measured: 8e-4 over one 0.5 s
//! period). That one sub-step is therefore redone with 100 steps of 10 us; the tests then
//! find agreement within 5e-5 with an independent 1 us Euler reference. At about 400 derivative evaluations per 0.1 s period the cost is
//! negligible on the host.

use super::{
    rk4, rk4_step, saturate, uniform_noise, Outcome, Plant, PlantError, PlantSpec, Termination,
};

/// Canonical name.
pub const NAME: &str = "car-on-hill";
/// Car mass.
pub const MASS: f64 = 1.0;
/// Gravity (m/s^2).
pub const G: f64 = 9.81;
/// Largest thrust magnitude.
pub const MAX_THRUST: f64 = 4.0;
/// The episode fails once `p < P_MIN`.
pub const P_MIN: f64 = -1.0;
/// The goal is reached once `p >= P_GOAL` (at a legal speed).
pub const P_GOAL: f64 = 1.0;
/// The episode fails once `|v| > V_LIMIT`.
pub const V_LIMIT: f64 = 3.0;
/// Default control period (s).
pub const DEFAULT_PERIOD: f64 = 0.1;
/// The slower control period the paper also reports (s).
pub const SLOW_PERIOD: f64 = 0.5;
/// Internal integration sub-step (s).
pub const SUB_STEP: f64 = 0.001;
/// A sub-step that crosses the curvature jump at `p = 0` is split into this many.
pub const KINK_REFINE: usize = 100;
/// Discount factor.
pub const DISCOUNT: f64 = 0.95;
/// Reward of a constraint violation.
pub const FAIL_REWARD: f64 = -1.0;
/// Reward of reaching the goal.
pub const GOAL_REWARD: f64 = 1.0;
/// Simulated time of an evaluation (and of a training episode), in seconds.
pub const HORIZON_SECONDS: f64 = 30.0;
/// Fixed test start: at rest at the bottom of the valley.
pub const TEST_START: [f64; 2] = [-0.5, 0.0];

/// Height of the hill at `p`.
pub fn hill(p: f64) -> f64 {
    if p < 0.0 {
        p * p + p
    } else {
        p / (1.0 + 5.0 * p * p).sqrt()
    }
}

/// Slope `H'(p)` of the hill.
pub fn hill_slope(p: f64) -> f64 {
    if p < 0.0 {
        2.0 * p + 1.0
    } else {
        (1.0 + 5.0 * p * p).powf(-1.5)
    }
}

/// Curvature `H''(p)` of the hill. It jumps from 2 to 0 at `p = 0`; the value at 0 is the
/// right-hand one, matching [`hill`]'s branch choice.
pub fn hill_curvature(p: f64) -> f64 {
    if p < 0.0 {
        2.0
    } else {
        -15.0 * p * (1.0 + 5.0 * p * p).powf(-2.5)
    }
}

/// The car on the hill of section 5.3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarOnHill {
    period: f64,
    noise: f64,
}

impl Default for CarOnHill {
    /// The paper's main setting: 0.1 s period, no actuator noise.
    fn default() -> Self {
        CarOnHill {
            period: DEFAULT_PERIOD,
            noise: 0.0,
        }
    }
}

impl CarOnHill {
    /// A car controlled every `period` seconds (0.1 or 0.5, the two the paper reports), whose
    /// thrust gets uniform noise in `[-noise, noise]` (the paper's has none: pass 0).
    pub fn new(period: f64, noise: f64) -> Result<Self, PlantError> {
        let period = super::check_period(NAME, period, &[DEFAULT_PERIOD, SLOW_PERIOD], "0.1, 0.5")?;
        Ok(CarOnHill {
            period,
            noise: super::check_noise(noise)?,
        })
    }

    /// Half-width of the actuator noise.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// Sub-steps per control period; the allowed periods are whole multiples of [`SUB_STEP`].
    fn substeps(&self) -> usize {
        (self.period / SUB_STEP).round() as usize
    }

    /// `[p_dot, p_ddot]` at `x = [p, v]` under thrust `u`.
    pub fn derivative(x: &[f64; 2], u: f64) -> [f64; 2] {
        let (p, v) = (x[0], x[1]);
        let s = hill_slope(p);
        let c = hill_curvature(p);
        let q = 1.0 + s * s;
        [v, u / (MASS * q) - G * s / q - v * v * s * c / q]
    }

    /// `substeps` RK4 sub-steps of [`SUB_STEP`] under constant thrust `u`. A sub-step whose
    /// end lies on the other side of the kink at `p = 0` is redone as [`KINK_REFINE`] shorter
    /// steps: the acceleration jumps there, so the crossing step's velocity error is of order
    /// (jump × step) and shrinks only linearly with the step that straddles the kink.
    fn integrate(mut x: [f64; 2], u: f64, substeps: usize) -> [f64; 2] {
        let f = |x: &[f64; 2]| Self::derivative(x, u);
        for _ in 0..substeps {
            let trial = rk4_step(x, SUB_STEP, f);
            x = if (trial[0] < 0.0) == (x[0] < 0.0) {
                trial
            } else {
                rk4(x, SUB_STEP / KINK_REFINE as f64, KINK_REFINE, f)
            };
        }
        x
    }

    fn score(next: &[f64; 2]) -> Outcome {
        let (p, v) = (next[0], next[1]);
        // Tested as "legal" so that a NaN state counts as a violation.
        let legal = p >= P_MIN && v.abs() <= V_LIMIT;
        let (reward, termination) = if !legal {
            (FAIL_REWARD, Termination::Failed)
        } else if p >= P_GOAL {
            (GOAL_REWARD, Termination::Goal)
        } else {
            (0.0, Termination::Running)
        };
        Outcome {
            reward,
            termination,
        }
    }
}

impl Plant for CarOnHill {
    /// Horizons are 30 s of simulated time: 300 steps at 0.1 s, 60 at 0.5 s.
    fn spec(&self) -> PlantSpec {
        let horizon = (HORIZON_SECONDS / self.period).round() as usize;
        PlantSpec {
            name: NAME,
            state_names: &["p", "v"],
            action_ranges: &[(-MAX_THRUST, MAX_THRUST)],
            control_period: self.period,
            discount: DISCOUNT,
            goal_task: true,
            test_horizon: horizon,
            training_horizon: horizon,
            mirror_symmetric: false,
        }
    }
    /// Uniform over p in [-1, 1) and v in [-3, 3]: Ernst et al. drew their one-step transitions
    /// from the whole state space rather than from episodes starting in the valley.
    fn training_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        use rand::Rng;
        out[0] = rng.random_range(P_MIN..P_GOAL);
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
        let u = saturate(action[0], -MAX_THRUST, MAX_THRUST) + uniform_noise(rng, self.noise);
        let x = Self::integrate([state[0], state[1]], u, self.substeps());
        next[..2].copy_from_slice(&x);
        Self::score(&x)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn hill_functions_match_formulas() {
        // Hand-evaluated: H(-0.5) = 0.25 - 0.5; H(0.5) = 0.5 / sqrt(2.25) = 1/3.
        assert!((hill(-0.5) + 0.25).abs() < 1e-15);
        assert!((hill(0.5) - 1.0 / 3.0).abs() < 1e-15);
        assert!((hill(2.0) - 2.0 / 21f64.sqrt()).abs() < 1e-15);
        assert!((hill_slope(-0.5)).abs() < 1e-15);
        assert!((hill_slope(-1.0) + 1.0).abs() < 1e-15);
        assert!((hill_slope(0.5) - 1.0 / 3.375).abs() < 1e-15);
        assert_eq!(hill_curvature(-0.3), 2.0);
        assert!((hill_curvature(0.5) + 7.5 / 2.25f64.powf(2.5)).abs() < 1e-14);
    }

    #[test]
    fn slope_and_curvature_match_finite_differences() {
        let h = 1e-6;
        for p in [-0.9, -0.5, -0.1, 0.05, 0.3, 0.7, 1.0] {
            let fd_slope = (hill(p + h) - hill(p - h)) / (2.0 * h);
            let fd_curv = (hill_slope(p + h) - hill_slope(p - h)) / (2.0 * h);
            assert!((fd_slope - hill_slope(p)).abs() < 1e-8, "slope at {p}");
            assert!(
                (fd_curv - hill_curvature(p)).abs() < 1e-7,
                "curvature at {p}"
            );
        }
    }

    #[test]
    fn hill_and_slope_are_continuous_at_zero() {
        let e = 1e-12;
        assert!((hill(-e) - hill(0.0)).abs() < 1e-11 && (hill(e) - hill(0.0)).abs() < 1e-11);
        assert!((hill_slope(-e) - 1.0).abs() < 1e-11 && (hill_slope(0.0) - 1.0).abs() < 1e-15);
        // The curvature does jump: documented, and the reason for the fine sub-step.
        assert_eq!(hill_curvature(-e), 2.0);
        assert!(hill_curvature(0.0).abs() < 1e-15);
    }

    #[test]
    fn goal_and_failure_boundaries() {
        let run = |x: [f64; 2]| CarOnHill::score(&x);
        assert_eq!(run([1.0, 2.0]).termination, Termination::Goal);
        assert_eq!(run([1.0, 2.0]).reward, 1.0);
        assert_eq!(run([1.0, 3.0]).termination, Termination::Goal);
        assert_eq!(run([1.0, -3.0]).termination, Termination::Goal);
        let just_below_goal = f64::from_bits(1.0f64.to_bits() - 1);
        assert_eq!(
            run([just_below_goal, 0.0]).termination,
            Termination::Running
        );
        assert_eq!(run([just_below_goal, 0.0]).reward, 0.0);
        let too_fast = f64::from_bits(3.0f64.to_bits() + 1);
        assert_eq!(run([1.0, too_fast]).termination, Termination::Failed);
        assert_eq!(run([0.0, -too_fast]).termination, Termination::Failed);
        assert_eq!(run([0.0, -too_fast]).reward, -1.0);
        assert_eq!(run([-1.0, 0.0]).termination, Termination::Running);
        let past_left = f64::from_bits((-1.0f64).to_bits() + 1);
        assert!(past_left < -1.0);
        assert_eq!(run([past_left, 0.0]).termination, Termination::Failed);
        assert_eq!(run([past_left, 0.0]).reward, -1.0);
        assert_eq!(run([f64::NAN, 0.0]).termination, Termination::Failed);
    }

    fn drive(
        car: &CarOnHill,
        policy: impl Fn(&[f64; 2]) -> f64,
        steps: usize,
    ) -> Vec<([f64; 2], Outcome)> {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut x = TEST_START;
        let mut out = Vec::new();
        for _ in 0..steps {
            let mut n = [0.0; 2];
            let o = car.step(&x, &[policy(&x)], &mut rng, &mut n);
            out.push((n, o));
            if o.termination.is_terminal() {
                break;
            }
            x = n;
        }
        out
    }

    #[test]
    fn full_thrust_from_the_valley_cannot_climb() {
        let traj = drive(&CarOnHill::default(), |_| 4.0, 100);
        assert_eq!(traj.len(), 100, "episode ended early: {:?}", traj.last());
        assert!(traj.iter().all(|(x, _)| x[0] < 1.0));
    }

    #[test]
    fn pumping_energy_reaches_the_goal() {
        // Back up first, then push with the motion: a bang-bang swing that should solve it.
        let traj = drive(
            &CarOnHill::default(),
            |x| {
                if x[1] < 0.0 || (x[1] == 0.0 && x[0] > -0.6) {
                    -4.0
                } else {
                    4.0
                }
            },
            300,
        );
        let (_, last) = traj.last().unwrap();
        assert_eq!(last.termination, Termination::Goal, "{:?}", traj.last());
        assert_eq!(last.reward, 1.0);
    }

    #[test]
    fn matches_independent_euler_simulation() {
        // Ernst et al.'s scheme, written out separately with the hill inline: explicit Euler.
        // At their 1 ms step it agrees to within Euler's own O(h) error; refined 1000-fold it
        // converges onto our RK4 trajectory, which is what an independent check of the ODE
        // (rather than of one discretisation) needs.
        let euler = |mut p: f64, mut v: f64, u: f64, period: f64, h: f64| {
            for _ in 0..(period / h).round() as usize {
                let (s, c) = if p < 0.0 {
                    (2.0 * p + 1.0, 2.0)
                } else {
                    let r = 1.0 + 5.0 * p * p;
                    (1.0 / (r * r.sqrt()), -15.0 * p / (r * r * r.sqrt()))
                };
                let acc =
                    u / (1.0 + s * s) - 9.81 * s / (1.0 + s * s) - v * v * s * c / (1.0 + s * s);
                p += h * v;
                v += h * acc;
            }
            (p, v)
        };
        for (period, u, x0) in [
            (0.1, 4.0, [-0.5, 0.0]),
            (0.1, -4.0, [0.2, 1.5]),
            (0.1, 3.0, [-0.05, 2.0]),
            (0.5, 1.0, [-0.8, 2.0]),
            (0.5, -2.0, [0.4, -0.5]),
        ] {
            let car = CarOnHill::new(period, 0.0).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let mut n = [0.0; 2];
            car.step(&x0, &[u], &mut rng, &mut n);
            let (p, v) = euler(x0[0], x0[1], u, period, 1e-3);
            assert!(
                (n[0] - p).abs() < 2e-2 && (n[1] - v).abs() < 2e-2,
                "1 ms: {n:?} vs {p}, {v}"
            );
            let (p, v) = euler(x0[0], x0[1], u, period, 1e-6);
            assert!(
                (n[0] - p).abs() < 5e-5 && (n[1] - v).abs() < 5e-5,
                "1 us: {n:?} vs {p}, {v}"
            );
        }
    }

    #[test]
    fn horizons_and_starts() {
        let fast = CarOnHill::default();
        let slow = CarOnHill::new(0.5, 0.0).unwrap();
        assert_eq!((fast.test_horizon(), fast.training_horizon()), (300, 300));
        assert_eq!((slow.test_horizon(), slow.training_horizon()), (60, 60));
        assert!(CarOnHill::new(0.2, 0.0).is_err());
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut x = [9.0; 2];
        fast.test_start(&mut rng, &mut x);
        assert_eq!(x, [-0.5, 0.0]);
        for _ in 0..1000 {
            fast.training_start(&mut rng, &mut x);
            assert!((-1.0..1.0).contains(&x[0]) && x[1].abs() <= 3.0);
        }
    }
}
