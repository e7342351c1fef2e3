use bas_runtime::{Controller, Policy};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{train_random, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};
use firmware_sim::{run, LoopConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let algo: LearnerKind = args
        .get(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(LearnerKind::Lspi);
    let ctl: ControllerChoice = args
        .get(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(ControllerChoice::Bas);
    let episodes: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1000);
    let domain: Domain = args
        .get(4)
        .map(|s| s.parse().unwrap())
        .unwrap_or(Domain::Pendulum);
    let cfg = TrainConfig::paper(domain, algo, ctl).unwrap();
    let plant = build(domain, &PlantConfig::default()).unwrap();
    let t0 = std::time::Instant::now();
    let trained = train_random(
        plant.as_ref(),
        &cfg,
        episodes,
        1,
        &bas_trainer::progress::Silent,
    )
    .unwrap();
    println!("trained in {:?}: {:?}", t0.elapsed(), trained.report);
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let mut c = Controller::new(policy);
    let cfg = LoopConfig {
        episodes: 20,
        seed: 1000,
        ..LoopConfig::default()
    };
    let r = run(plant.as_ref(), &mut c, &cfg).unwrap();
    for (e, ep) in r.episodes.iter().enumerate() {
        println!("episode {e}: steps {} ok {}", ep.steps, ep.success);
    }
    println!(
        "success {:.0}% mean |a| {:.3}",
        100.0 * r.success_rate,
        r.mean_abs_action[0]
    );
}
