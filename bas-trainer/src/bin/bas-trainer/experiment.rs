//! `bas-trainer experiment` and `bas-trainer merge`: arguments, progress and the printed
//! tables; the experiments themselves are the library's (`bas_trainer::experiment`).

use std::path::PathBuf;
use std::time::Instant;

use bas_trainer::experiment::shard::merge_partials;
use bas_trainer::experiment::{format_table, run_one_with, Protocol, Shard, NAMES};
use bas_trainer::{Result, TrainError};

use crate::Bar;

/// `bas-trainer experiment ...`.
#[derive(Clone, Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Which experiment: pendulum, double-integrator, car-on-hill, anytime, bicycle, or all.
    pub which: String,
    /// Output directory; each experiment writes into `OUT/<experiment>/`.
    #[arg(long)]
    pub out: PathBuf,
    /// Repetitions (independent sample sets); default: the paper's protocol (100; car-on-hill
    /// 10), or the quick preset's.
    #[arg(long)]
    pub reps: Option<usize>,
    /// Test episodes per controller (default 100; the deterministic double integrator and
    /// car need only one and always run one).
    #[arg(long)]
    pub test_episodes: Option<usize>,
    /// The small preset: finishes in minutes on two cores and still shows every effect.
    #[arg(long)]
    pub quick: bool,
    /// Run only slice K of N of the repetitions (1 <= K <= N) and write a partial result
    /// for `bas-trainer merge`.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Base seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Pendulum only: every controller also learns from its samples' mirror images
    /// (`train --mirror`), a departure from the paper's protocol.
    #[arg(long)]
    pub mirror: bool,
    /// Bicycle only: the controllers to run, comma-separated (default: all six, see
    /// EXPERIMENTS.md); the shards of one sweep must name the same ones, and `merge`
    /// joins sweeps of different controllers.
    #[arg(long, value_delimiter = ',')]
    pub controllers: Vec<String>,
    /// Bicycle only: the numbers of random training episodes, comma-separated (default
    /// 100,300,1000).
    #[arg(long, value_delimiter = ',')]
    pub episodes: Vec<usize>,
}

/// `bas-trainer merge`.
#[derive(Clone, Debug, clap::Args)]
pub struct MergeArgs {
    /// Partial results (`partial-K-of-N.json`), or directories to search for them
    /// (recursively), e.g. the `--out` directories of the shards.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output directory (outputs go to `OUT/<experiment>/`, as for a single run).
    #[arg(long)]
    pub out: PathBuf,
}

/// `bas-trainer experiment ...`: runs, writes, prints the headline tables.
pub fn run_experiment(args: &ExperimentArgs) -> Result<()> {
    let names: Vec<&str> = if args.which == "all" {
        NAMES.to_vec()
    } else {
        vec![args.which.as_str()]
    };
    let protocols = names
        .iter()
        .map(|n| {
            let p = Protocol::of(n, args.quick, args.reps, args.test_episodes, args.seed)?;
            let p = if args.mirror { p.mirrored()? } else { p };
            if args.controllers.is_empty() && args.episodes.is_empty() {
                Ok(p)
            } else {
                p.bicycle_subset(&args.controllers, &args.episodes)
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let work = || -> Result<()> {
        for p in &protocols {
            let t0 = Instant::now();
            let bar = Bar::new(p.name());
            let rows = run_one_with(p, &args.out, args.shard, &bar)?;
            bar.finish_and_clear();
            let dir = args.out.join(p.name());
            match args.shard {
                Some(s) => println!(
                    "{}: shard {s} done in {:.1} s; wrote {}",
                    p.name(),
                    t0.elapsed().as_secs_f64(),
                    dir.join(s.file_name()).display()
                ),
                None => {
                    print!(
                        "{}",
                        format_table(
                            &format!(
                                "{} ({} reps{})",
                                p.name(),
                                p.common().reps,
                                if p.common().quick { ", quick" } else { "" }
                            ),
                            &rows
                        )
                    );
                    println!(
                        "({:.1} s; outputs in {})\n",
                        t0.elapsed().as_secs_f64(),
                        dir.display()
                    );
                }
            }
        }
        Ok(())
    };
    match args.jobs {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| TrainError::Config(format!("--jobs {n}: {e}")))?
            .install(work),
        None => work(),
    }
}

/// `bas-trainer merge`: combines shards and writes the outputs a single run would.
pub fn run_merge(args: &MergeArgs) -> Result<()> {
    for (protocol, records) in merge_partials(&args.inputs)? {
        let dir = args.out.join(protocol.name());
        let rows = protocol.finish(&records, &dir)?;
        print!(
            "{}",
            format_table(
                &format!(
                    "{} ({} reps, merged)",
                    protocol.name(),
                    protocol.common().reps
                ),
                &rows
            )
        );
        println!("(outputs in {})\n", dir.display());
    }
    Ok(())
}
