//! Environment samples `(s, a, r, s')`: random episodes from a plant, and CSV files.
//!
//! CSV header: `episode,step,s0,...,a0,...,reward,next_s0,...,terminal`, where `a` is the
//! chosen action before actuator noise and `terminal` is 0 or 1 (1 only for a real
//! termination, not for an episode cut at its maximum length).

use std::io::Write;
use std::path::Path;

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use firmware_sim::plants::{Plant, Termination, MAX_STATE};

use crate::error::{Result, TrainError};

/// One environment transition.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Episode number.
    pub episode: u32,
    /// Step within the episode.
    pub step: u32,
    /// State `s`.
    pub state: Vec<f64>,
    /// Chosen action `a` (before actuator noise).
    pub action: Vec<f64>,
    /// Reward `r`.
    pub reward: f64,
    /// Next state `s'`.
    pub next: Vec<f64>,
    /// Whether `s'` is terminal (nothing to bootstrap from).
    pub terminal: bool,
}

/// A set of transitions of one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Samples {
    /// Number of state variables.
    pub state_dim: usize,
    /// Number of action variables.
    pub action_dim: usize,
    /// The transitions.
    pub rows: Vec<Transition>,
}

/// How random training actions are drawn: uniformly from the controller's action set.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionSet {
    /// Each variable uniformly from `levels` evenly spaced values including both ends
    /// (the `2^N` BAS grid, or an exhaustive controller's `K`).
    Grid {
        /// `(lo, hi, levels)` per variable.
        vars: Vec<(f64, f64, u32)>,
    },
    /// Uniformly one of these action vectors (a discrete controller's set).
    Listed(Vec<Vec<f64>>),
}

impl ActionSet {
    fn draw(&self, rng: &mut dyn RngCore, out: &mut Vec<f64>) {
        out.clear();
        match self {
            ActionSet::Grid { vars } => {
                for &(lo, hi, levels) in vars {
                    let k = rng.random_range(0..levels.max(1));
                    let v = if levels <= 1 {
                        0.5 * (lo + hi)
                    } else if k + 1 == levels {
                        hi
                    } else {
                        lo + (hi - lo) * k as f64 / (levels - 1) as f64
                    };
                    out.push(v);
                }
            }
            ActionSet::Listed(list) => {
                let i = rng.random_range(0..list.len().max(1));
                if let Some(a) = list.get(i) {
                    out.extend_from_slice(a);
                }
            }
        }
    }
}

/// The random generator of episode `e` of a run seeded with `seed`: its own ChaCha
/// stream, so episodes are reproducible one by one and independent of each other.
pub fn episode_rng(seed: u64, e: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(e);
    r
}

/// Collects `episodes` random episodes: each starts at `plant.training_start` and takes
/// uniformly random actions from `set` until termination or the plant's training
/// horizon.
pub fn collect(plant: &dyn Plant, episodes: usize, set: &ActionSet, seed: u64) -> Samples {
    collect_with_progress(
        plant,
        episodes,
        set,
        seed,
        &indicatif::ProgressBar::hidden(),
    )
}

/// [`collect`], advancing `progress` by one per episode.
pub fn collect_with_progress(
    plant: &dyn Plant,
    episodes: usize,
    set: &ActionSet,
    seed: u64,
    progress: &indicatif::ProgressBar,
) -> Samples {
    progress.set_length(episodes as u64);
    let sd = plant.state_dim();
    let mut rows = Vec::new();
    let mut a = Vec::new();
    for e in 0..episodes {
        let mut rng = episode_rng(seed, e as u64);
        let mut s = [0f64; MAX_STATE];
        plant.training_start(&mut rng, &mut s[..sd]);
        for t in 0..plant.training_horizon() {
            set.draw(&mut rng, &mut a);
            let mut next = [0f64; MAX_STATE];
            let out = plant.step(&s[..sd], &a, &mut rng, &mut next[..sd]);
            let terminal = out.termination != Termination::Running;
            rows.push(Transition {
                episode: e as u32,
                step: t as u32,
                state: s[..sd].to_vec(),
                action: a.clone(),
                reward: out.reward,
                next: next[..sd].to_vec(),
                terminal,
            });
            if terminal {
                break;
            }
            s = next;
        }
        progress.inc(1);
    }
    Samples {
        state_dim: sd,
        action_dim: plant.action_dim(),
        rows,
    }
}

impl Samples {
    /// The CSV header for this shape.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["episode".to_string(), "step".to_string()];
        h.extend((0..self.state_dim).map(|i| format!("s{i}")));
        h.extend((0..self.action_dim).map(|i| format!("a{i}")));
        h.push("reward".into());
        h.extend((0..self.state_dim).map(|i| format!("next_s{i}")));
        h.push("terminal".into());
        h
    }

    /// These transitions followed by their mirror images `(-s, -a, r, -s')`, as episodes
    /// numbered after the last one. For a plant whose
    /// [`mirror_symmetric`](firmware_sim::plants::PlantSpec::mirror_symmetric) holds, each
    /// image is a transition the plant could have produced with the same reward, so this
    /// doubles the data without another episode (and makes the learned policy as
    /// symmetric as the basis).
    pub fn with_mirror_images(&self) -> Samples {
        let offset = self
            .rows
            .iter()
            .map(|r| r.episode)
            .max()
            .map_or(0, |e| e + 1);
        let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<f64>>();
        let images = self.rows.iter().map(|r| Transition {
            episode: r.episode.saturating_add(offset),
            step: r.step,
            state: neg(&r.state),
            action: neg(&r.action),
            reward: r.reward,
            next: neg(&r.next),
            terminal: r.terminal,
        });
        let mut rows = self.rows.clone();
        rows.extend(images);
        Samples {
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            rows,
        }
    }

    /// Every transition's reward, in order.
    pub fn rewards(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.reward).collect()
    }

    /// Every transition's discount for learning: `gamma`, or 0 where the next state is
    /// terminal (nothing to bootstrap from).
    pub fn discounts(&self, gamma: f64) -> Vec<f64> {
        self.rows
            .iter()
            .map(|r| if r.terminal { 0.0 } else { gamma })
            .collect()
    }

    /// Checks that the set is non-empty, of one shape, and finite.
    pub fn validate(&self) -> Result<()> {
        if self.rows.is_empty() {
            return Err(TrainError::Samples("no transitions".into()));
        }
        for (i, r) in self.rows.iter().enumerate() {
            if r.state.len() != self.state_dim
                || r.next.len() != self.state_dim
                || r.action.len() != self.action_dim
            {
                return Err(TrainError::Samples(format!("row {i} has the wrong shape")));
            }
            let finite = r
                .state
                .iter()
                .chain(&r.action)
                .chain(&r.next)
                .all(|v| v.is_finite())
                && r.reward.is_finite();
            if !finite {
                return Err(TrainError::Samples(format!(
                    "row {i} (episode {}, step {}) has a NaN or infinite value",
                    r.episode, r.step
                )));
            }
        }
        Ok(())
    }

    /// Writes the CSV to any writer. Floats are printed shortest-round-trip, so reading
    /// the file back gives the same bits.
    pub fn write_csv(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(self.header())?;
        let mut rec = Vec::new();
        for r in &self.rows {
            rec.clear();
            rec.push(r.episode.to_string());
            rec.push(r.step.to_string());
            rec.extend(r.state.iter().map(|v| v.to_string()));
            rec.extend(r.action.iter().map(|v| v.to_string()));
            rec.push(r.reward.to_string());
            rec.extend(r.next.iter().map(|v| v.to_string()));
            rec.push(u8::from(r.terminal).to_string());
            out.write_record(&rec)?;
        }
        out.flush()
    }

    /// Writes the CSV to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::atomic::write_with(path, |w| self.write_csv(w))
    }

    /// Reads a CSV written by [`save`](Self::save) (or by hand, with the same header).
    /// Errors name the line and column.
    pub fn load(path: &Path) -> Result<Samples> {
        let file = std::fs::File::open(path).map_err(|e| TrainError::io(path, e))?;
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(file);
        let bad = |line: u64, column: &str, message: String| TrainError::Csv {
            path: path.to_path_buf(),
            line,
            column: column.to_string(),
            message,
        };
        let header: Vec<String> = rdr
            .headers()
            .map_err(|e| bad(1, "1", e.to_string()))?
            .iter()
            .map(|s| s.trim().to_string())
            .collect();
        let count = |prefix: &str| {
            header
                .iter()
                .filter(|h| {
                    h.strip_prefix(prefix).is_some_and(|rest| {
                        !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit())
                    })
                })
                .count()
        };
        let sd = count("s");
        let ad = count("a");
        let shape = Samples {
            state_dim: sd,
            action_dim: ad,
            rows: vec![],
        };
        if sd == 0 || ad == 0 || header != shape.header() {
            return Err(bad(
                1,
                "1",
                format!(
                    "expected header {}",
                    if sd > 0 && ad > 0 {
                        shape.header().join(",")
                    } else {
                        "episode,step,s0,...,a0,...,reward,next_s0,...,terminal".into()
                    }
                ),
            ));
        }
        let mut rows = Vec::new();
        for (i, rec) in rdr.records().enumerate() {
            let line = i as u64 + 2;
            let rec = rec.map_err(|e| bad(line, "?", e.to_string()))?;
            if rec.len() != header.len() {
                return Err(bad(
                    line,
                    &(rec.len() + 1).min(header.len()).to_string(),
                    format!("expected {} fields, found {}", header.len(), rec.len()),
                ));
            }
            let num = |c: usize| -> Result<f64> {
                let field = rec.get(c).unwrap_or("").trim();
                let name = header.get(c).map(String::as_str).unwrap_or("?");
                let v: f64 = field.parse().map_err(|_| {
                    bad(
                        line,
                        &format!("{} ({name})", c + 1),
                        format!("'{field}' is not a number"),
                    )
                })?;
                if !v.is_finite() {
                    return Err(bad(
                        line,
                        &format!("{} ({name})", c + 1),
                        format!("'{field}' is not finite"),
                    ));
                }
                Ok(v)
            };
            let int = |c: usize| -> Result<u32> {
                let field = rec.get(c).unwrap_or("").trim();
                field.parse().map_err(|_| {
                    bad(
                        line,
                        &format!(
                            "{} ({})",
                            c + 1,
                            header.get(c).map(String::as_str).unwrap_or("?")
                        ),
                        format!("'{field}' is not a non-negative integer"),
                    )
                })
            };
            let episode = int(0)?;
            let step = int(1)?;
            let state = (0..sd).map(|j| num(2 + j)).collect::<Result<Vec<_>>>()?;
            let action = (0..ad)
                .map(|j| num(2 + sd + j))
                .collect::<Result<Vec<_>>>()?;
            let reward = num(2 + sd + ad)?;
            let next = (0..sd)
                .map(|j| num(3 + sd + ad + j))
                .collect::<Result<Vec<_>>>()?;
            let tcol = 3 + 2 * sd + ad;
            let terminal = match rec.get(tcol).map(str::trim) {
                Some("0") | Some("false") => false,
                Some("1") | Some("true") => true,
                other => {
                    return Err(bad(
                        line,
                        &format!("{} (terminal)", tcol + 1),
                        format!("'{}' is not 0 or 1", other.unwrap_or("")),
                    ))
                }
            };
            rows.push(Transition {
                episode,
                step,
                state,
                action,
                reward,
                next,
                terminal,
            });
        }
        let s = Samples {
            state_dim: sd,
            action_dim: ad,
            rows,
        };
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use firmware_sim::plants::{build, Domain, PlantConfig};

    fn grid(plant: &dyn Plant, bits: u8) -> ActionSet {
        let (lo, hi) = plant.action_range(0);
        ActionSet::Grid {
            vars: vec![(lo, hi, 1 << bits)],
        }
    }

    #[test]
    fn mirror_images_follow_the_samples() {
        let p = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let s = collect(p.as_ref(), 20, &grid(p.as_ref(), 8), 4);
        let m = s.with_mirror_images();
        let n = s.rows.len();
        assert_eq!(m.rows.len(), 2 * n);
        assert_eq!(&m.rows[..n], &s.rows[..]);
        let last = s.rows.iter().map(|r| r.episode).max().unwrap();
        for (r, i) in s.rows.iter().zip(&m.rows[n..]) {
            assert_eq!(i.episode, r.episode + last + 1);
            assert_eq!(
                (i.step, i.reward, i.terminal),
                (r.step, r.reward, r.terminal)
            );
            let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<_>>();
            assert_eq!(
                (&i.state, &i.action, &i.next),
                (&neg(&r.state), &neg(&r.action), &neg(&r.next))
            );
        }
        m.validate().unwrap();
    }

    #[test]
    fn random_pendulum_episodes_look_like_the_papers() {
        let p = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let s = collect(p.as_ref(), 100, &grid(p.as_ref(), 8), 1);
        // A random policy drops the pendulum within about ten steps.
        let per_episode = s.rows.len() as f64 / 100.0;
        assert!((4.0..30.0).contains(&per_episode), "{per_episode}");
        assert_eq!(s.rows.iter().filter(|r| r.terminal).count(), 100);
        // Actions are on the 8-bit grid.
        for r in &s.rows {
            let k = (r.action[0] + 50.0) / 100.0 * 255.0;
            assert!((k - k.round()).abs() < 1e-9);
        }
        assert_eq!(s, collect(p.as_ref(), 100, &grid(p.as_ref(), 8), 1));
        assert_ne!(s, collect(p.as_ref(), 100, &grid(p.as_ref(), 8), 2));
    }

    #[test]
    fn csv_round_trips_exactly() {
        let p = build(Domain::CarOnHill, &PlantConfig::default()).unwrap();
        let s = collect(p.as_ref(), 5, &grid(p.as_ref(), 3), 7);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.csv");
        s.save(&path).unwrap();
        assert_eq!(Samples::load(&path).unwrap(), s);
    }

    #[test]
    fn malformed_csv_names_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.csv");
        let head = "episode,step,s0,s1,a0,reward,next_s0,next_s1,terminal\n";
        let cases = [
            (
                format!("{head}0,0,1,2,3,4,5,6,0\n0,1,1,x,3,4,5,6,0\n"),
                "line 3, column 4 (s1)",
            ),
            (
                format!("{head}0,0,1,2,3,NaN,5,6,0\n"),
                "line 2, column 6 (reward)",
            ),
            (
                format!("{head}0,0,1,2,3,4,5,6,2\n"),
                "line 2, column 9 (terminal)",
            ),
            (format!("{head}0,0,1,2,3\n"), "line 2"),
            ("episode,step,x\n".to_string(), "line 1"),
            (head.to_string(), "no transitions"),
        ];
        for (text, want) in cases {
            std::fs::write(&path, text).unwrap();
            let e = Samples::load(&path).unwrap_err().to_string();
            assert!(e.contains(want), "{e} lacks {want}");
            assert!(!e.contains('\n'));
        }
    }
}
