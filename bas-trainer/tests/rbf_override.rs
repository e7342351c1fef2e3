//! `TrainConfig::rbf`: another radial function and width on the preset grid, and the
//! errors for a preset without a grid or a width that is not positive.
use bas_runtime::{Basis, BasisSpec, Policy, RbfKernel};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{samples, train, Algo, TrainConfig};
use firmware_sim::plants::Domain;

#[test]
fn the_preset_grid_takes_the_given_kernel_and_width() {
    let mut cfg = TrainConfig::new(Domain::Pendulum, Algo::Lspi, ControllerChoice::Bas);
    let plant = cfg.build_plant().unwrap();
    let preset = cfg.template(plant.as_ref()).unwrap().spec;
    cfg.rbf = Some((RbfKernel::Gaussian, 2.0));
    let t = cfg.template(plant.as_ref()).unwrap().spec;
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
    let set = cfg.action_set(plant.as_ref()).unwrap();
    let data = samples::collect(plant.as_ref(), 20, &set, 3);
    let trained = train(&data, &cfg, &indicatif::ProgressBar::hidden()).unwrap();
    let policy = Policy::new_checked(&trained.blob).unwrap();
    match policy.basis() {
        Basis::Rbf(r) => assert_eq!((r.kernel(), r.sigma()), (RbfKernel::Gaussian, 2.0)),
        _ => panic!("not an RBF policy"),
    }
}

#[test]
fn an_rbf_kernel_needs_a_preset_grid_and_a_positive_width() {
    let mut cfg = TrainConfig::new(Domain::DoubleIntegrator, Algo::Lspi, ControllerChoice::Bas);
    let plant = cfg.build_plant().unwrap();
    cfg.rbf = Some((RbfKernel::Gaussian, 1.0));
    let Err(e) = cfg.template(plant.as_ref()) else {
        panic!("an RBF kernel for the polynomial preset was accepted");
    };
    let e = e.to_string();
    assert!(e.contains("not an RBF grid"), "{e}");
    let mut cfg = TrainConfig::new(Domain::Pendulum, Algo::Lspi, ControllerChoice::Bas);
    let plant = cfg.build_plant().unwrap();
    for bad in [0.0, -1.0, f32::NAN] {
        cfg.rbf = Some((RbfKernel::Distance, bad));
        let Err(e) = cfg.template(plant.as_ref()) else {
            panic!("sigma {bad} was accepted");
        };
        let e = e.to_string();
        assert!(e.contains("must be a positive number"), "{e}");
    }
}
