//! Environment samples `(s, a, r, s')`: random episodes from a plant, and CSV files.
//!
//! CSV header: `episode,step,s0,...,a0,...,reward,next_s0,...,terminal`, where `a` is the
//! chosen action before actuator noise and `terminal` is 0 or 1 (1 only for a real
//! termination, not for an episode cut at its maximum length).

use std::io::Write;
use std::path::Path;

use rand::{Rng, RngCore};

use firmware_sim::episode::{Episode, Start};
use firmware_sim::plants::Plant;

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
    /// Whether `s'` is terminal (nothing to bootstrap from): Gymnasium's `terminated`.
    pub terminal: bool,
    /// Whether the episode was cut here without terminating (a time limit): Gymnasium's
    /// `truncated`. Learning still bootstraps from `s'`.
    pub truncated: bool,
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
    /// Each variable uniformly from its own grid: the `2^N` values of a BAS search, or
    /// an exhaustive controller's `K`, as the runtime's `ActionSpace::value_of` gives
    /// them (skew included), so that every drawn action is one the controller can take.
    Grid {
        /// The grid's values, per variable (at least one each).
        vars: Vec<Vec<f64>>,
    },
    /// Uniformly one of these action vectors (a discrete controller's set).
    Listed(Vec<Vec<f64>>),
}

impl ActionSet {
    fn draw(&self, rng: &mut dyn RngCore, out: &mut Vec<f64>) {
        out.clear();
        match self {
            ActionSet::Grid { vars } => {
                for values in vars {
                    let levels = u32::try_from(values.len()).unwrap_or(u32::MAX);
                    let k = rng.random_range(0..levels.max(1));
                    out.push(values.get(k as usize).copied().unwrap_or_default());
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

/// Collects `episodes` random episodes: each starts at `plant.training_start` and takes
/// uniformly random actions from `set` until termination or the plant's training
/// horizon.
pub fn collect(plant: &dyn Plant, episodes: usize, set: &ActionSet, seed: u64) -> Samples {
    collect_with_progress(plant, episodes, set, seed, &crate::progress::Silent)
}

/// [`collect`], advancing `progress` by one per episode.
pub fn collect_with_progress(
    plant: &dyn Plant,
    episodes: usize,
    set: &ActionSet,
    seed: u64,
    progress: &dyn crate::progress::Progress,
) -> Samples {
    progress.start(episodes as u64);
    let sd = plant.state_dim();
    let mut rows = Vec::new();
    let mut a = Vec::new();
    let horizon = plant.training_horizon();
    for e in 0..episodes {
        let mut episode = Episode::new(plant, Start::Training, seed, e as u64);
        for t in 0..horizon {
            set.draw(&mut episode.streams.action, &mut a);
            let state = episode.state().to_vec();
            let out = episode.step(&a);
            let terminal = out.termination.is_terminal();
            rows.push(Transition {
                episode: e as u32,
                step: t as u32,
                state,
                action: a.clone(),
                reward: out.reward,
                next: episode.state().to_vec(),
                terminal,
                truncated: !terminal && t + 1 == horizon,
            });
            if terminal {
                break;
            }
        }
        progress.advance();
    }
    Samples {
        state_dim: sd,
        action_dim: plant.action_dim(),
        rows,
    }
}

impl Samples {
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
            truncated: r.truncated,
        });
        let mut rows = self.rows.clone();
        rows.extend(images);
        Samples {
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            rows,
        }
    }

    /// The states of about `at_most` transitions spread evenly over the set (every one
    /// when there are fewer), in `f32` as a policy reads them: where a diagnosis walks.
    pub fn spread_states(&self, at_most: usize) -> Vec<Vec<f32>> {
        self.rows
            .iter()
            .step_by((self.rows.len() / at_most.max(1)).max(1))
            .map(|r| r.state.iter().map(|&x| x as f32).collect())
            .collect()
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

    /// Writes the transitions CSV to any writer, with `names`' columns. Floats are
    /// printed shortest-round-trip, so reading the file back gives the same bits.
    pub fn write_csv(&self, names: &Columns, w: &mut dyn Write) -> std::io::Result<()> {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(names.header())?;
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
            rec.push(u8::from(r.truncated).to_string());
            out.write_record(&rec)?;
        }
        out.flush()
    }

    /// Writes the CSV to `path` atomically.
    pub fn save(&self, names: &Columns, path: &Path) -> Result<()> {
        crate::atomic::write_with(path, |w| self.write_csv(names, w))
    }

    /// Reads a transitions CSV without a problem spec: the states are the columns `x`
    /// that have a `next_x`, the actions the columns between the last state and
    /// `reward` (Gymnasium's order, and `collect`'s, also before problem specs).
    pub fn load(path: &Path) -> Result<Samples> {
        let header = crate::logged::header_of(path)?;
        let states: Vec<String> = header
            .iter()
            .filter(|h| header.contains(&format!("next_{h}")))
            .cloned()
            .collect();
        let last_state = header
            .iter()
            .rposition(|h| states.contains(h))
            .map_or(0, |i| i + 1);
        let reward = header
            .iter()
            .position(|h| h == "reward")
            .unwrap_or(header.len());
        let actions = header
            .get(last_state..reward.max(last_state))
            .unwrap_or_default()
            .to_vec();
        let names = Columns { states, actions };
        Ok(crate::logged::read(path, &names, None)?.samples)
    }
}

/// The names of a transitions CSV's state and action columns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Columns {
    /// State columns; the next state's are `next_<name>`.
    pub states: Vec<String>,
    /// Action columns.
    pub actions: Vec<String>,
}

impl Columns {
    /// `s0, s1, ..` and `a0, a1, ..`.
    pub fn numbered(states: usize, actions: usize) -> Columns {
        Columns {
            states: (0..states).map(|i| format!("s{i}")).collect(),
            actions: (0..actions).map(|i| format!("a{i}")).collect(),
        }
    }

    /// The problem's variable names.
    pub fn of(problem: &crate::Problem) -> Columns {
        Columns {
            states: problem.states.iter().map(|s| s.name.clone()).collect(),
            actions: problem.actions.iter().map(|a| a.name.clone()).collect(),
        }
    }

    /// The header [`Samples::write_csv`] writes: Gymnasium's order.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["episode".to_string(), "step".to_string()];
        h.extend(self.states.iter().cloned());
        h.extend(self.actions.iter().cloned());
        h.push("reward".into());
        h.extend(self.states.iter().map(|n| format!("next_{n}")));
        h.push("terminated".into());
        h.push("truncated".into());
        h
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use firmware_sim::plants::{build, Domain, PlantConfig};

    fn grid(plant: &dyn Plant, bits: u8) -> ActionSet {
        let (lo, hi) = plant.action_range(0);
        let n = 1u32 << bits;
        ActionSet::Grid {
            vars: vec![(0..n)
                .map(|k| lo + (hi - lo) * f64::from(k) / f64::from(n - 1))
                .collect()],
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
        s.save(&Columns::numbered(2, 1), &path).unwrap();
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
