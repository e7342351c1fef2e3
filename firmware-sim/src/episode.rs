//! One episode of a plant: its random streams, its start and its steps. The closed loop's
//! test episodes and the trainer's random training episodes both run through
//! [`Episode`], so that both draw from the same layout of streams.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::plants::{Outcome, Plant, MAX_PLANT_STATE};

/// Which start an episode draws: the plant's training or test distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// [`Plant::training_start`].
    Training,
    /// [`Plant::test_start`].
    Test,
}

/// The random streams of one episode, each its own ChaCha stream of the run's seed, so
/// that drawing more from one never shifts another: episode `e` owns streams `3e` (the
/// plant: its start and its noise), `3e + 1` (the sensors) and `3e + 2` (the actions of
/// a random policy).
#[derive(Clone, Debug)]
pub struct Streams {
    /// The plant's start and its actuator or process noise.
    pub plant: ChaCha8Rng,
    /// Sensor noise of a test episode.
    pub sensor: ChaCha8Rng,
    /// The actions of a random (training) policy.
    pub action: ChaCha8Rng,
}

impl Streams {
    /// The streams of episode `episode` of a run seeded with `seed`.
    pub fn new(seed: u64, episode: u64) -> Self {
        let stream = |k: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(episode.wrapping_mul(3).wrapping_add(k));
            r
        };
        Streams {
            plant: stream(0),
            sensor: stream(1),
            action: stream(2),
        }
    }
}

/// An episode in progress: the plant's state and the episode's streams.
pub struct Episode<'p> {
    plant: &'p dyn Plant,
    state: [f64; MAX_PLANT_STATE],
    /// The episode's random streams; the plant's is used by [`step`](Self::step).
    pub streams: Streams,
    steps: usize,
}

impl<'p> Episode<'p> {
    /// Episode `episode` of a run seeded with `seed`, at a start drawn from `start`.
    pub fn new(plant: &'p dyn Plant, start: Start, seed: u64, episode: u64) -> Self {
        let mut streams = Streams::new(seed, episode);
        let mut state = [0f64; MAX_PLANT_STATE];
        let sd = plant.state_dim();
        match start {
            Start::Training => plant.training_start(&mut streams.plant, &mut state[..sd]),
            Start::Test => plant.test_start(&mut streams.plant, &mut state[..sd]),
        }
        Episode {
            plant,
            state,
            streams,
            steps: 0,
        }
    }

    /// The current state (`state_dim` values).
    pub fn state(&self) -> &[f64] {
        &self.state[..self.plant.state_dim()]
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Applies `action` (already within the plant's ranges) for one control period,
    /// the plant's noise drawn from its own stream, and moves to the next state.
    pub fn step(&mut self, action: &[f64]) -> Outcome {
        let sd = self.plant.state_dim();
        let mut next = [0f64; MAX_PLANT_STATE];
        let out = self.plant.step(
            &self.state[..sd],
            action,
            &mut self.streams.plant,
            &mut next[..sd],
        );
        self.state = next;
        self.steps += 1;
        out
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::plants::{build, Domain, PlantConfig};
    use rand::Rng;

    #[test]
    fn streams_are_independent_and_reproducible() {
        let mut a = Streams::new(7, 3);
        let mut b = Streams::new(7, 3);
        // Drawing from one stream does not move another.
        let _: u64 = a.sensor.random();
        assert_eq!(a.action.random::<u64>(), b.action.random::<u64>());
        assert_eq!(a.plant.random::<u64>(), b.plant.random::<u64>());
        let mut c = Streams::new(7, 4);
        assert_ne!(
            Streams::new(7, 3).plant.random::<u64>(),
            c.plant.random::<u64>()
        );
    }

    #[test]
    fn an_episode_steps_the_plant_from_its_start() {
        let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let mut e = Episode::new(plant.as_ref(), Start::Test, 1, 0);
        let mut rng = Streams::new(1, 0).plant;
        let mut s = [0f64; 2];
        plant.test_start(&mut rng, &mut s);
        assert_eq!(e.state(), &s[..]);
        let mut next = [0f64; 2];
        let want = plant.step(&s, &[10.0], &mut rng, &mut next);
        let got = e.step(&[10.0]);
        assert_eq!(
            (got.reward, got.termination),
            (want.reward, want.termination)
        );
        assert_eq!(e.state(), &next[..]);
        assert_eq!(e.steps(), 1);
    }
}
