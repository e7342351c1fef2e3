//! `TrainConfig::set_rbf`: another radial function and width on the spec's grid, and the
//! errors for a spec without a grid or a width that is not positive.
use bas_runtime::{Basis, BasisSpec, Policy, RbfKernel};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::progress::Silent;
use bas_trainer::{samples, train, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

#[test]
fn the_preset_grid_takes_the_given_kernel_and_width() {
    let mut cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let preset = cfg.template().unwrap().spec;
    cfg.set_rbf(RbfKernel::Gaussian, 2.0).unwrap();
    let t = cfg.template().unwrap().spec;
    match (&preset.basis, &t.basis) {
        (
            BasisSpec::Rbf {
                kernel: k0,
                sigma: s0,
                levels: l0,
                ..
            },
            BasisSpec::Rbf {
                kernel,
                sigma,
                levels,
                ..
            },
        ) => {
            assert_eq!((*k0, *s0), (RbfKernel::Distance, 1.0));
            assert_eq!((*kernel, *sigma), (RbfKernel::Gaussian, 2.0));
            assert_eq!(levels, l0, "the grid stays the preset's");
        }
        other => panic!("not RBF grids: {other:?}"),
    }
    // And the trained blob carries it.
    let set = cfg.action_set().unwrap();
    let data = samples::collect(plant.as_ref(), 20, &set, 3);
    let trained = train(&data, &cfg, &Silent).unwrap();
    let policy = Policy::new_checked(&trained.blob).unwrap();
    match policy.basis() {
        Basis::Rbf(r) => assert_eq!((r.kernel(), r.sigma()), (RbfKernel::Gaussian, 2.0)),
        _ => panic!("not an RBF policy"),
    }
}

#[test]
fn an_rbf_kernel_needs_a_preset_grid_and_a_positive_width() {
    let mut cfg = TrainConfig::paper(
        Domain::DoubleIntegrator,
        LearnerKind::Lspi,
        ControllerChoice::Bas,
    )
    .unwrap();
    let Err(e) = cfg.set_rbf(RbfKernel::Gaussian, 1.0) else {
        panic!("an RBF kernel for the polynomial spec was accepted");
    };
    let e = e.to_string();
    assert!(e.contains("of an rbf architecture"), "{e}");
    let mut cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    for bad in [0.0, -1.0, f32::NAN] {
        let Err(e) = cfg.set_rbf(RbfKernel::Distance, bad) else {
            panic!("sigma {bad} was accepted");
        };
        let e = e.to_string();
        assert!(e.contains("architecture.sigma") && e.contains("> 0"), "{e}");
    }
}
