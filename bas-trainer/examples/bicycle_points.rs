//! Some points of `bas-trainer experiment bicycle`'s default protocol, for when the whole
//! sweep is more compute than is at hand: the same jobs, seeds and outputs, with fewer
//! controllers, episode counts or repetitions.
//!
//! `cargo run --release -p bas-trainer --example bicycle_points -- OUT REPS EPISODES
//! CONTROLLER...`, e.g. `-- /tmp/bike 3 1000 discrete:3 axes`; `LOOKAHEAD=N`,
//! `TEST_EPISODES=N` and `BITS=N` (per action variable) override those settings.

use bas_trainer::experiment::{bicycle, format_table, run_one, Protocol};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, reps, episodes, controllers @ ..] = args.as_slice() else {
        return Err("usage: OUT REPS EPISODES[,EPISODES..] CONTROLLER...".into());
    };
    let mut p = bicycle::Protocol::preset(false);
    p.common.reps = reps.parse()?;
    p.episodes = episodes
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    if !controllers.is_empty() {
        p.controllers = controllers.to_vec();
    }
    if let Ok(v) = std::env::var("LOOKAHEAD") {
        p.lookahead = v.parse()?;
    }
    if let Ok(v) = std::env::var("BITS") {
        p.bits = v.parse()?;
    }
    if let Ok(v) = std::env::var("TEST_EPISODES") {
        p.common.test_episodes = v.parse()?;
    }
    let t0 = std::time::Instant::now();
    let rows = run_one(&Protocol::Bicycle(p), std::path::Path::new(out), None)?;
    print!("{}", format_table("bicycle (some points)", &rows));
    println!("({:.0} s)", t0.elapsed().as_secs_f64());
    Ok(())
}
