//! Policies and controllers shared by the integration tests.
#![allow(dead_code)]

use bas_runtime::{ActionSpec, BasisSpec, ControllerSpec, MathKernel, PolicySpec, SkewSpec};

/// Gains of the hand-written pendulum PD law `F = KP theta + KD theta_dot` (N per rad,
/// N per rad/s). Linearised, the closed loop is `theta'' = ((g - a m l KP / M') theta -
/// a m l KD / M' theta_dot) ...`: with a m l = 0.1 it needs KP > 98; 150 and 30 give a
/// well-damped loop (natural frequency ~3 rad/s, damping ratio ~0.9).
pub const KP: f32 = 150.0;
/// Derivative gain, see [`KP`].
pub const KD: f32 = 30.0;

/// The PD law clipped to the actuator's range.
pub fn pd(s: &[f32]) -> f32 {
    (KP * s[0] + KD * s[1]).clamp(-50.0, 50.0)
}

/// A BAS policy over `(theta, theta_dot, F)` whose binary decision is "increase" exactly
/// when the search point is below the PD force: block values `-(u* - a)` (decrease) and
/// `u* - a` (increase), a linear polynomial. The search therefore ends on the grid action
/// nearest `clip(u*)`, a PD law quantised to `bits`.
pub fn pd_bas(bits: u8) -> PolicySpec {
    PolicySpec {
        domain: "pendulum".into(),
        state_dim: 2,
        discount: 0.95,
        kernel: MathKernel::Exact,
        actions: vec![ActionSpec {
            lo: -50.0,
            hi: 50.0,
            bits,
            skew: SkewSpec::Linear,
        }],
        normalise: vec![(0.0, 1.0); 3],
        basis: BasisSpec::Poly {
            inputs: 3,
            terms: vec![vec![1, 0, 0], vec![0, 1, 0], vec![0, 0, 1]],
        },
        controller: ControllerSpec::Bas,
        weights: vec![-KP, -KD, 1.0, KP, KD, -1.0],
    }
}

/// The blob of [`pd_bas`].
pub fn pd_blob(bits: u8) -> Vec<u8> {
    pd_bas(bits).to_blob().expect("valid spec")
}

/// A one-dimensional tracking policy of a domain that is no plant.
pub fn tracking_blob() -> Vec<u8> {
    let mut spec = pd_bas(6);
    spec.domain = "tracking".into();
    spec.to_blob().expect("valid spec")
}
