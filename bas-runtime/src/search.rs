//! The fixed-bit binary search of Algorithm 2, over one or more action variables.
//!
//! [`Search`] is the walk itself, separate from any policy: the runtime asks a policy at
//! each point, and the trainer replays the same walk to expand an environment sample into
//! the binary samples of section 3.2. One implementation serves both, so a sample's
//! search points are exactly the points the deployed search visits.
//!
//! With `n` action variables each step is one joint decision among `2^n` choices: bit `j`
//! of a choice set means "increase variable `j`", clear means "decrease". Variables with
//! fewer bits than the longest finish early; after that only choices with their bit clear
//! are allowed, and the variable stays where it is.

use crate::action::ActionSpace;
use crate::MAX_ACTIONS;

/// For each action variable `j`, the choices (bits `0..16` of a mask) with bit `j` set.
const WITH_BIT: [u16; MAX_ACTIONS] = [0xAAAA, 0xCCCC, 0xF0F0, 0xFF00];

/// The state of one binary action search.
#[derive(Clone, Debug)]
pub struct Search<'s, 'a> {
    spaces: &'s [ActionSpace<'a>],
    points: [u32; MAX_ACTIONS],
    step: u8,
    steps: u8,
    /// The allowed choices at this step (see [`allowed_mask`](Self::allowed_mask)), kept
    /// because a query asks for them twice (the argmax, then `apply`).
    allowed: u16,
}

impl<'s, 'a> Search<'s, 'a> {
    /// A search at the centre of every range. At most [`MAX_ACTIONS`] spaces are used.
    pub fn new(spaces: &'s [ActionSpace<'a>]) -> Self {
        let spaces = spaces.get(..spaces.len().min(MAX_ACTIONS)).unwrap_or(&[]);
        let mut points = [0u32; MAX_ACTIONS];
        for (p, s) in points.iter_mut().zip(spaces) {
            *p = s.centre();
        }
        let steps = spaces.iter().map(|s| s.bits()).max().unwrap_or(0);
        let mut search = Search {
            spaces,
            points,
            step: 0,
            steps,
            allowed: 0,
        };
        search.allowed = search.allowed_at_step();
        search
    }

    /// Number of decisions the whole search makes: the largest resolution in bits.
    #[inline]
    pub fn steps(&self) -> u8 {
        self.steps
    }

    /// Decisions made so far.
    #[inline]
    pub fn step(&self) -> u8 {
        self.step
    }

    /// Whether all decisions are made.
    #[inline]
    pub fn done(&self) -> bool {
        self.step >= self.steps
    }

    /// Number of joint choices at each step, `2^n`.
    #[inline]
    pub fn choices(&self) -> usize {
        1usize << self.spaces.len()
    }

    /// Current search points, in half grid steps from each `lo`.
    #[inline]
    pub fn points(&self) -> &[u32] {
        self.points.get(..self.spaces.len()).unwrap_or(&[])
    }

    /// Writes the action value at the current point of each variable into `out`.
    #[inline]
    pub fn values(&self, out: &mut [f32]) {
        for ((o, s), &p) in out.iter_mut().zip(self.spaces).zip(&self.points) {
            *o = s.value_at(p);
        }
    }

    /// Whether `choice` is allowed at the current step: variables that have made all
    /// their decisions must have their bit clear.
    #[inline]
    pub fn allowed(&self, choice: usize) -> bool {
        choice < 16 && u32::from(self.allowed) >> choice & 1 == 1
    }

    /// The allowed choices as a bit mask (bit `c` set when [`allowed`](Self::allowed)`(c)`),
    /// as [`argmax`](crate::basis::argmax) takes them.
    #[inline]
    pub fn allowed_mask(&self) -> u64 {
        u64::from(self.allowed)
    }

    /// All 2^n choices (at most 2^MAX_ACTIONS = 16), less those that set the bit of a
    /// variable whose decisions are all made.
    fn allowed_at_step(&self) -> u16 {
        let all = u16::MAX >> (16 - self.choices().min(16));
        self.spaces
            .iter()
            .zip(WITH_BIT)
            .filter(|(s, _)| self.step >= s.bits())
            .fold(all, |m, (_, with)| m & !with)
    }

    /// Takes decision `choice` and moves to the next point. Does nothing once done or for
    /// a choice that is not allowed.
    #[inline]
    pub fn apply(&mut self, choice: usize) {
        if self.done() || !self.allowed(choice) {
            return;
        }
        for (j, (p, s)) in self.points.iter_mut().zip(self.spaces).enumerate() {
            let d = s.delta(self.step);
            // The walk cannot leave [0, span]: the deltas of the remaining steps sum to
            // the distance from the centre to either end. Saturation only guards that.
            *p = if choice & (1 << j) != 0 {
                p.saturating_add(d).min(s.span())
            } else {
                p.saturating_sub(d)
            };
        }
        self.step += 1;
        self.allowed = self.allowed_at_step();
    }

    /// The choice that walks toward grid indices `targets` (one per variable, `0..2^N`),
    /// as the expansion of section 3.2 needs: increase where the target lies above the
    /// current point. The current point of an unfinished variable is never a grid
    /// action, so there are no ties.
    #[inline]
    pub fn choice_toward(&self, targets: &[u32]) -> usize {
        let mut c = 0usize;
        for (j, ((s, &p), &k)) in self
            .spaces
            .iter()
            .zip(&self.points)
            .zip(targets)
            .enumerate()
        {
            if self.step < s.bits() && k.saturating_mul(2) > p {
                c |= 1 << j;
            }
        }
        c
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod test {
    use super::*;
    use crate::action::Skew;
    use crate::le::F32s;
    use proptest::prelude::*;
    extern crate std;
    use std::vec::Vec;

    fn run(spaces: &[ActionSpace<'_>], choices: &[usize]) -> Vec<f32> {
        let mut s = Search::new(spaces);
        for &c in choices {
            s.apply(c);
        }
        let mut out = [0f32; MAX_ACTIONS];
        s.values(&mut out);
        out[..spaces.len()].to_vec()
    }

    #[test]
    fn papers_example() {
        // Section 3.2: 3 bits over [1, 8], decisions -1, -1, +1 give 2.0, visiting 4.5,
        // 2.5 and 1.5.
        let space = [ActionSpace::new(1.0, 8.0, 3, Skew::Linear).unwrap()];
        let mut s = Search::new(&space);
        let mut seen = Vec::new();
        for c in [0, 0, 1] {
            let mut v = [0f32; 1];
            s.values(&mut v);
            seen.push(v[0]);
            s.apply(c);
        }
        assert_eq!(seen, [4.5, 2.5, 1.5]);
        assert_eq!(run(&space, &[0, 0, 1]), [2.0]);
        assert!(s.done());
    }

    #[test]
    fn end_points_are_reached() {
        let space = [ActionSpace::new(-50.0, 50.0, 8, Skew::Linear).unwrap()];
        assert_eq!(run(&space, &[0; 8]), [-50.0]);
        assert_eq!(run(&space, &[1; 8]), [50.0]);
        let one = [ActionSpace::new(-1.0, 1.0, 1, Skew::Linear).unwrap()];
        assert_eq!(run(&one, &[0]), [-1.0]);
        assert_eq!(run(&one, &[1]), [1.0]);
    }

    #[test]
    fn anytime_points_are_interval_centres() {
        // After k decisions the point is the centre of the remaining candidates.
        let space = [ActionSpace::new(0.0, 255.0, 8, Skew::Linear).unwrap()];
        assert_eq!(run(&space, &[]), [127.5]);
        assert_eq!(run(&space, &[1]), [191.5]);
        assert_eq!(run(&space, &[1, 0]), [159.5]);
    }

    /// Every grid index, reached by walking toward it: the property "every one of the
    /// 2^N actions is reachable", and the inverse "walking toward k ends at k".
    fn reaches_every_index(space: ActionSpace<'_>) {
        let spaces = [space];
        let mut ends = Vec::new();
        for k in 0..space.levels() {
            let mut s = Search::new(&spaces);
            while !s.done() {
                let c = s.choice_toward(&[k]);
                s.apply(c);
            }
            assert_eq!(s.points()[0], 2 * k);
            let mut v = [0f32];
            s.values(&mut v);
            assert_eq!(v[0], space.grid_value(k));
            ends.push(v[0]);
        }
        assert_eq!(ends.first(), Some(&space.lo()));
        assert_eq!(ends.last(), Some(&space.hi()));
        // Strictly increasing when linear; a strong skew may round neighbours near the
        // centre to the same f32, so there only monotone.
        if space.skew() == Skew::Linear {
            assert!(ends.windows(2).all(|w| w[0] < w[1]));
        } else {
            assert!(ends.windows(2).all(|w| w[0] <= w[1]));
        }
    }

    #[test]
    fn every_grid_action_is_reachable() {
        for bits in 1..=12 {
            reaches_every_index(ActionSpace::new(-3.0, 7.0, bits, Skew::Linear).unwrap());
            reaches_every_index(ActionSpace::new(-3.0, 7.0, bits, Skew::Power(2.5)).unwrap());
        }
        let t: Vec<u8> = [0.0f32, 0.1, 0.5, 2.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let table = Skew::Table(F32s::new_checked(&t).unwrap());
        for bits in [1, 4, 9] {
            reaches_every_index(ActionSpace::new(0.0, 2.0, bits, table).unwrap());
        }
    }

    #[test]
    fn joint_decisions_cover_the_product_grid() {
        let spaces = [
            ActionSpace::new(-1.0, 1.0, 3, Skew::Linear).unwrap(),
            ActionSpace::new(0.0, 10.0, 2, Skew::Power(2.0)).unwrap(),
        ];
        let mut seen = std::collections::BTreeSet::new();
        for k0 in 0..8u32 {
            for k1 in 0..4u32 {
                let mut s = Search::new(&spaces);
                while !s.done() {
                    let c = s.choice_toward(&[k0, k1]);
                    assert!(s.allowed(c));
                    s.apply(c);
                }
                assert_eq!(s.step(), 3);
                assert_eq!(s.points(), &[2 * k0, 2 * k1]);
                seen.insert((k0, k1));
            }
        }
        assert_eq!(seen.len(), 32);
        // The 2-bit variable has finished after 2 steps: its bit may not be set.
        let mut s = Search::new(&spaces);
        s.apply(3);
        s.apply(3);
        assert!(s.allowed(1) && !s.allowed(2) && !s.allowed(3));
        let before = s.points().to_vec();
        s.apply(2);
        assert_eq!(s.points(), &before[..]);
    }

    proptest! {
        #[test]
        fn any_decisions_stay_in_range(
            bits in 1u8..=24,
            lo in -1.0e3f32..1.0e3,
            width in 1.0e-3f32..1.0e3,
            choices in proptest::collection::vec(0usize..2, 0..30),
            power in 0.2f32..4.0,
        ) {
            for skew in [Skew::Linear, Skew::Power(power)] {
                let space = [ActionSpace::new(lo, lo + width, bits, skew).unwrap()];
                let mut s = Search::new(&space);
                for &c in &choices {
                    s.apply(c);
                    prop_assert!(s.points()[0] <= space[0].span());
                }
                prop_assert_eq!(s.step() as usize, choices.len().min(bits as usize));
                let mut v = [0f32];
                s.values(&mut v);
                prop_assert!(v[0] >= space[0].lo() && v[0] <= space[0].hi());
                if s.done() {
                    // A finished search sits on a grid action.
                    prop_assert_eq!(s.points()[0] % 2, 0);
                }
            }
        }
    }
}
