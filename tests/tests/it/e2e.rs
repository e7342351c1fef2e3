//! Train -> blob -> runtime -> plant, with the paper's settings where they are cheap
//! enough for `cargo test`.

use bas_runtime::trainer_support::PolicyValues;
use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use bas_trainer::dataset::{block_values, input, push_features, weight_bytes};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{Architecture, Levels};
use bas_trainer::progress::Silent;
use bas_trainer::{train_random, Learner, LearnerKind, TrainConfig, Trained};
use firmware_sim::closed_loop::{run, LoopConfig, Report};
use firmware_sim::plants::{build, Domain, PlantConfig};
use rand::{Rng, SeedableRng};

/// The paper's problem for `domain` with `controller` learned by `algo`.
fn paper(domain: Domain, algo: LearnerKind, controller: ControllerChoice) -> TrainConfig {
    TrainConfig::paper(domain, algo, controller).unwrap()
}

/// `cfg` trained on `episodes` random episodes of the default `domain` plant.
fn train(cfg: &TrainConfig, domain: Domain, episodes: usize, seed: u64) -> Trained {
    train_on(cfg, domain, PlantConfig::default(), episodes, seed)
}

fn train_on(
    cfg: &TrainConfig,
    domain: Domain,
    plant: PlantConfig,
    episodes: usize,
    seed: u64,
) -> Trained {
    let plant = build(domain, &plant).unwrap();
    train_random(plant.as_ref(), cfg, episodes, seed, &Silent).unwrap()
}

fn evaluate(
    trained: &Trained,
    domain: Domain,
    plant: PlantConfig,
    episodes: usize,
    seed: u64,
) -> Report {
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let mut ctl = Controller::new(policy);
    let plant = build(domain, &plant).unwrap();
    run(
        plant.as_ref(),
        &mut ctl,
        &LoopConfig {
            episodes,
            seed,
            ..LoopConfig::default()
        },
    )
    .unwrap()
}

fn noise(n: f64) -> PlantConfig {
    PlantConfig {
        noise: Some(n),
        period: None,
    }
}

/// The headline: 1,000 random episodes, BAS-LSPI at 8 bits, 100 test episodes
/// of 3,000 steps.
#[test]
fn pendulum_bas_lspi_balances_with_little_force() {
    let cfg = paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas);
    let trained = train(&cfg, Domain::Pendulum, 1000, 11);
    let lspi = trained.report.lspi.as_ref().unwrap();
    assert!(lspi.converged && lspi.iterations <= 20, "{lspi:?}");
    let r10 = evaluate(&trained, Domain::Pendulum, noise(10.0), 100, 5);
    assert!(r10.success_rate >= 0.99, "10 N: {}", r10.success_rate);
    assert!(
        r10.mean_abs_action[0] <= 8.0,
        "mean force {}",
        r10.mean_abs_action[0]
    );
    // Under twice the training noise most episodes still balance, with more force. The
    // paper reports 99.64% over 100 controllers; ours vary by training seed (README,
    // Results: mean 98.3% over 100 seeds, 70 of them at 99% or more), so this asserts a
    // floor that every seed we measured clears. A too-large ridge fails it (1e-5: 0%).
    let r20 = evaluate(&trained, Domain::Pendulum, noise(20.0), 100, 6);
    assert!(r20.success_rate >= 0.8, "20 N: {}", r20.success_rate);
    assert!(r20.mean_abs_action[0] > r10.mean_abs_action[0]);
    // With every sample's mirror image (`--mirror`, the same episodes), the 20 N success
    // over 100 training seeds is 99.1% and the lowest 94% (README); a floor again.
    let mirrored = TrainConfig {
        mirror: true,
        ..cfg.clone()
    };
    let tm = train(&mirrored, Domain::Pendulum, 1000, 11);
    let m20 = evaluate(&tm, Domain::Pendulum, noise(20.0), 100, 6);
    assert!(
        m20.success_rate >= 0.9,
        "20 N, mirrored: {}",
        m20.success_rate
    );
    // Same seed, same blob: training is deterministic.
    assert_eq!(train(&cfg, Domain::Pendulum, 1000, 11).blob, trained.blob);

    // Three actions balance too, with much more force.
    let three = paper(
        Domain::Pendulum,
        LearnerKind::Lspi,
        ControllerChoice::Discrete(3),
    );
    let t3 = train(&three, Domain::Pendulum, 1000, 11);
    let r3 = evaluate(&t3, Domain::Pendulum, noise(10.0), 100, 5);
    assert!(r3.success_rate >= 0.9, "3 actions: {}", r3.success_rate);
    assert!(
        r3.mean_abs_action[0] > 1.2 * r10.mean_abs_action[0],
        "3 actions {} vs BAS {}",
        r3.mean_abs_action[0],
        r10.mean_abs_action[0]
    );
    assert!(r3.mean_return < r10.mean_return);
}

#[test]
fn pendulum_bas_fqi_least_squares_balances() {
    let mut cfg = paper(Domain::Pendulum, LearnerKind::Fqi, ControllerChoice::Bas);
    cfg.problem.learner.set_iterations(300);
    let trained = train(&cfg, Domain::Pendulum, 1000, 11);
    let r = evaluate(&trained, Domain::Pendulum, noise(10.0), 20, 5);
    assert!(r.success_rate >= 0.95, "FQI: {}", r.success_rate);
    assert!(
        r.mean_abs_action[0] <= 12.0,
        "FQI force {}",
        r.mean_abs_action[0]
    );
}

/// The trainer's greedy decisions, computed from its cached features and f32 weights,
/// equal the runtime's for the exported blob, on 10,000 random augmented states, and a
/// search replayed with them equals `decide`.
#[test]
fn trainer_and_runtime_decide_alike() {
    let cfg = paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas);
    let trained = train(&cfg, Domain::Pendulum, 200, 3);
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let nf = policy.basis().features();
    let bytes = weight_bytes(&trained.spec.weights);
    let w = bas_runtime::trainer_support::le::F32s::new_checked(&bytes).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut ctl = Controller::new(policy.clone());
    for _ in 0..10_000 {
        let s = [
            rng.random_range(-1.6f32..1.6),
            rng.random_range(-4.0f32..4.0),
        ];
        let a = [rng.random_range(-50.0f32..50.0)];
        let z = input(&policy, &s, &a);
        let mut phi = Vec::new();
        push_features(&policy, &z, &mut phi);
        let mut v = [0f32; 2];
        block_values(&phi, w, nf, &mut v);
        let trainer =
            bas_runtime::trainer_support::argmax(&v, bas_runtime::trainer_support::ANY_BLOCK).0;
        let runtime = policy
            .greedy(
                &z[..policy.inputs()],
                bas_runtime::trainer_support::ANY_BLOCK,
            )
            .0;
        assert_eq!(trainer, runtime, "state {s:?} action {a:?}");

        // The whole search, replayed with the trainer's rule.
        let mut search = bas_runtime::Search::new(policy.actions());
        while !search.done() {
            let mut p = [0f32];
            search.values(&mut p);
            let mut phi = Vec::new();
            push_features(&policy, &input(&policy, &s, &p), &mut phi);
            block_values(&phi, w, nf, &mut v);
            search.apply(
                bas_runtime::trainer_support::argmax(&v, bas_runtime::trainer_support::ANY_BLOCK).0,
            );
        }
        let mut p = [0f32];
        search.values(&mut p);
        let d = ctl.decide(&s, UNLIMITED, &mut SimCounter::new()).unwrap();
        assert_eq!(d.action[0].to_bits(), p[0].to_bits());
    }
}

/// The same for sequential BAS on the bicycle's two actions (over a quadratic in the
/// state and both actions, cheap to learn): the trainer's greedy choice among the current
/// variable's two blocks, from all four blocks' values, equals the runtime's two-block
/// query, and the search replayed with it equals `decide`. Learned by LSPI and FQI.
#[test]
fn trainer_and_runtime_decide_alike_sequentially() {
    for algo in [LearnerKind::Lspi, LearnerKind::Fqi] {
        let mut problem = bas_trainer::Problem::paper(Domain::Bicycle);
        problem.controller = ControllerChoice::BasSeq;
        problem.architecture = Architecture::Polynomial {
            degree: Some(2),
            terms: None,
        };
        problem.learner = Learner::default_for(algo);
        problem.learner.set_iterations(10);
        let trained = train(&TrainConfig::new(problem), Domain::Bicycle, 40, 5);
        assert_eq!(
            trained.report.learning_samples,
            8 * trained.report.transitions
        );
        let policy = Policy::new_checked(&trained.blob).unwrap();
        assert_eq!(
            (policy.blocks(), policy.controller().name()),
            (4, "bas-sequential")
        );
        let nf = policy.basis().features();
        let bytes = weight_bytes(&trained.spec.weights);
        let w = bas_runtime::trainer_support::le::F32s::new_checked(&bytes).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        let mut ctl = Controller::new(policy.clone());
        let mut increases = [0usize; 2];
        for _ in 0..2_000 {
            let s = [
                rng.random_range(-0.2f32..0.2),
                rng.random_range(-2.0f32..2.0),
                rng.random_range(-1.3f32..1.3),
                rng.random_range(-6.0f32..6.0),
            ];
            let mut search = bas_runtime::search::SequentialSearch::new(policy.actions());
            while !search.done() {
                let mut p = [0f32; 2];
                search.values(&mut p);
                let z = input(&policy, &s, &p);
                let mut phi = Vec::new();
                push_features(&policy, &z, &mut phi);
                let mut v = [0f32; 4];
                block_values(&phi, w, nf, &mut v);
                let trainer = bas_runtime::trainer_support::argmax(&v, search.allowed_mask()).0;
                let runtime = policy
                    .greedy_pair(&z[..policy.inputs()], search.first_block())
                    .0;
                assert_eq!(trainer, runtime, "state {s:?} point {p:?}");
                increases[search.variable()] += trainer & 1;
                search.apply_block(trainer);
            }
            let mut p = [0f32; 2];
            search.values(&mut p);
            let d = ctl.decide(&s, UNLIMITED, &mut SimCounter::new()).unwrap();
            assert_eq!((d.queries, d.bits), (8, 4));
            assert_eq!(d.action[0].to_bits(), p[0].to_bits());
            assert_eq!(d.action[1].to_bits(), p[1].to_bits());
        }
        // The learned policy is not a constant: both variables are increased somewhere
        // and decreased somewhere.
        for (j, &inc) in increases.iter().enumerate() {
            assert!(
                inc > 0 && inc < 8_000,
                "{algo}: variable {j} increased {inc} of 8000 times"
            );
        }
    }
}

#[test]
fn double_integrator_bas_beats_discrete() {
    let episodes = 300;
    let bas = train(
        &paper(
            Domain::DoubleIntegrator,
            LearnerKind::Lspi,
            ControllerChoice::Bas,
        ),
        Domain::DoubleIntegrator,
        episodes,
        4,
    );
    let rb = evaluate(&bas, Domain::DoubleIntegrator, PlantConfig::default(), 1, 0);
    for m in [3u16, 5] {
        let d = train(
            &paper(
                Domain::DoubleIntegrator,
                LearnerKind::Lspi,
                ControllerChoice::Discrete(m),
            ),
            Domain::DoubleIntegrator,
            episodes,
            4,
        );
        let rd = evaluate(&d, Domain::DoubleIntegrator, PlantConfig::default(), 1, 0);
        assert!(
            rb.mean_return > rd.mean_return,
            "BAS {} vs {m} actions {}",
            rb.mean_return,
            rd.mean_return
        );
    }
}

#[test]
fn car_on_the_hill_bas_fqi_trees_reaches_the_goal() {
    // 0.5 s control period: a handful of steps to the goal, so a small FQI suffices.
    let mut cfg = paper(
        Domain::CarOnHill,
        LearnerKind::FqiTrees,
        ControllerChoice::Bas,
    );
    let slow = PlantConfig {
        period: Some(0.5),
        noise: None,
    };
    cfg.problem.set_bits(4);
    if let Architecture::Trees { trees, .. } = &mut cfg.problem.architecture {
        *trees = 10;
    }
    cfg.problem.learner.set_iterations(40);
    let trained = train_on(&cfg, Domain::CarOnHill, slow, 600, 2);
    let r = evaluate(&trained, Domain::CarOnHill, slow, 1, 0);
    assert_eq!(r.success_rate, 1.0, "{:?}", r.episodes);
    assert!(r.mean_steps <= 20.0, "{}", r.mean_steps);
}

#[test]
fn every_controller_trains_exports_and_runs() {
    let cases = [
        (
            Domain::Pendulum,
            LearnerKind::Lspi,
            ControllerChoice::Exhaustive(5),
        ),
        (Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Aam),
        (
            Domain::Pendulum,
            LearnerKind::Fqi,
            ControllerChoice::Discrete(3),
        ),
        (
            Domain::DoubleIntegrator,
            LearnerKind::Fqi,
            ControllerChoice::Exhaustive(9),
        ),
        (
            Domain::CarOnHill,
            LearnerKind::FqiTrees,
            ControllerChoice::Discrete(2),
        ),
        (Domain::CarOnHill, LearnerKind::Lspi, ControllerChoice::Bas),
        (Domain::Pendulum, LearnerKind::Fqi, ControllerChoice::BasSeq),
        (
            Domain::CarOnHill,
            LearnerKind::FqiTrees,
            ControllerChoice::BasSeq,
        ),
    ];
    for (domain, algo, controller) in cases {
        let mut problem = bas_trainer::Problem::paper(domain);
        problem.controller = controller;
        problem.learner = Learner::default_for(algo);
        if let Architecture::Trees { trees, .. } = &mut problem.architecture {
            *trees = 5;
        }
        if algo == LearnerKind::Lspi && domain == Domain::CarOnHill {
            // The car's spec has trees; LSPI learns it over a grid the user gives.
            problem.architecture = Architecture::Rbf {
                math: bas_runtime::MathKernel::Exact,
                kernel: bas_runtime::RbfKernel::Gaussian,
                sigma: 0.35,
                constant: true,
                levels: Levels::Count(5),
            };
        }
        if algo != LearnerKind::Lspi {
            problem.learner.set_iterations(30);
        }
        let trained = train(&TrainConfig::new(problem), domain, 50, 1);
        assert!(trained.spec.weights.iter().all(|w| w.is_finite()));
        let policy = Policy::new_checked(&trained.blob).unwrap();
        assert_eq!(policy.domain(), domain.to_string());
        let want = match controller {
            ControllerChoice::BasSeq => "bas-sequential".to_string(),
            c => c.to_string().split(':').next().unwrap().to_string(),
        };
        assert_eq!(policy.controller().name(), want);
        let r = evaluate(&trained, domain, PlantConfig::default(), 2, 0);
        assert_eq!(r.episodes.len(), 2);
        assert_eq!(r.episodes.iter().map(|e| e.decide_errors).sum::<u64>(), 0);
    }
}
