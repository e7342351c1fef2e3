//! `--mirror`: learning from the samples and their mirror images gives a policy that
//! treats mirrored states alike, from the same episodes.
use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::progress::Silent;
use bas_trainer::{samples, train, train_random, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

/// Fraction of a grid of states at which the decision for `-s` is the mirror of the
/// decision for `s`.
fn mirrored_fraction(blob: &[u8]) -> f64 {
    let mut c = Controller::new(Policy::new_checked(blob).unwrap());
    let mut clock = SimCounter::new();
    let (mut same, mut n) = (0, 0);
    for i in -6..=6 {
        for j in -6..=6 {
            let s = [i as f32 * 0.08, j as f32 * 0.15];
            let a = c.decide(&s, UNLIMITED, &mut clock).unwrap().action[0];
            let b = c
                .decide(&[-s[0], -s[1]], UNLIMITED, &mut clock)
                .unwrap()
                .action[0];
            same += usize::from((a + b).abs() <= 1e-3 * (1.0 + a.abs()));
            n += 1;
        }
    }
    same as f64 / n as f64
}

#[test]
fn mirror_images_make_the_pendulum_policy_symmetric() {
    let mut cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let set = cfg.action_set().unwrap();
    let data = samples::collect(plant.as_ref(), 150, &set, 3);
    let bar = Silent;
    let plain = train(&data, &cfg, &bar).unwrap();
    cfg.mirror = true;
    let mirrored = train(&data, &cfg, &bar).unwrap();
    assert_eq!(mirrored.report.transitions, 2 * plain.report.transitions);
    let (p, m) = (
        mirrored_fraction(&plain.blob),
        mirrored_fraction(&mirrored.blob),
    );
    assert!(
        m >= 0.95,
        "mirrored training: {m} of states mirror (plain {p})"
    );
    assert!(m > p, "mirrored {m} vs plain {p}");
}

#[test]
fn mirror_is_refused_for_the_car() {
    let mut cfg = TrainConfig::paper(
        Domain::CarOnHill,
        LearnerKind::FqiTrees,
        ControllerChoice::Bas,
    )
    .unwrap();
    cfg.mirror = true;
    let plant = build(Domain::CarOnHill, &PlantConfig::default()).unwrap();
    let err = train_random(plant.as_ref(), &cfg, 3, 0, &Silent).unwrap_err();
    assert!(err.to_string().contains("not symmetric"), "{err}");
}
