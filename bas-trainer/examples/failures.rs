//! Where one pendulum controller fails: trains BAS-LSPI on `episodes` random episodes of
//! training seed `seed`, runs the 100 test episodes of the `seeds` example under
//! [-20, 20] N, and prints each failed episode's last six steps as `[theta, theta_dot |
//! force]`, then how many failures fell to each side.
//!
//! `cargo run --release -p bas-trainer --example failures -- <seed> [episodes] [--mirror]`
use bas_runtime::{Controller, Policy};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{samples, train, LearnerKind, TrainConfig};
use firmware_sim::closed_loop::{run, LoopConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = args.first().map_or(36, |s| s.parse().expect("seed"));
    let episodes: usize = args.get(1).map_or(1000, |s| s.parse().expect("episodes"));
    let mut cfg = TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas)
        .expect("spec");
    cfg.mirror = args.iter().any(|a| a == "--mirror");
    let noise = |n| PlantConfig {
        noise: Some(n),
        period: None,
    };
    let source = build(Domain::Pendulum, &noise(10.0)).expect("pendulum");
    let set = cfg.action_set().expect("action set");
    let data = samples::collect(source.as_ref(), episodes, &set, seed);
    let t = train(&data, &cfg, &bas_trainer::progress::Silent).expect("training");
    let plant = build(Domain::Pendulum, &noise(20.0)).expect("pendulum");
    let mut c = Controller::new(Policy::new_checked(&t.blob).expect("blob"));
    let lc = LoopConfig {
        episodes: 100,
        seed: 77,
        record_trace: true,
        ..LoopConfig::default()
    };
    let r = run(plant.as_ref(), &mut c, &lc).expect("closed loop");
    let trace = r.trace.as_deref().unwrap_or(&[]);
    let (mut left, mut right) = (0, 0);
    for (e, ep) in r.episodes.iter().enumerate().filter(|(_, ep)| !ep.success) {
        let rows: Vec<_> = trace.iter().filter(|x| x.episode as usize == e).collect();
        print!("episode {e} fails at step {}:", ep.steps);
        for x in &rows[rows.len().saturating_sub(6)..] {
            print!(
                " [{:.2}, {:.2} | {:.0}]",
                x.state()[0],
                x.state()[1],
                x.action()[0]
            );
        }
        println!();
        match rows.last() {
            Some(x) if x.state()[0] < 0.0 => left += 1,
            _ => right += 1,
        }
    }
    println!(
        "{} failures of 100: {left} with theta < 0, {right} with theta > 0",
        left + right
    );
}
