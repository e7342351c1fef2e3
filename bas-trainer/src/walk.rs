//! A BAS policy's search walked one decision at a time, whichever search it deploys: the
//! joint one (`bas`, `bas-levels`: `2^n` choices a step) or the sequential one (`bas-seq`:
//! 2 choices a step, one variable after the other). Distillation and the diagnosis walk
//! both through this, so that each is written once for every BAS kind.

use bas_runtime::search::SequentialSearch;
use bas_runtime::{ActionSpace, ControllerKind, Policy, Search};

/// One search, at some point of its walk.
#[derive(Clone, Debug)]
pub enum Walk<'s, 'a> {
    /// Section 3.3's joint search; with `levels`, every step has its own blocks.
    Joint {
        /// The search.
        search: Search<'s, 'a>,
        /// Whether each step evaluates its own `2^n` blocks (`bas-levels`).
        levels: bool,
    },
    /// ADPRL 2011's search, one variable at a time (blocks `2j`, `2j + 1` for variable `j`).
    Sequential(SequentialSearch<'s, 'a>),
}

impl<'s, 'a> Walk<'s, 'a> {
    /// The search of a BAS controller over `spaces`, from the centre; `None` for the
    /// other kinds.
    pub fn new(kind: &ControllerKind<'_>, spaces: &'s [ActionSpace<'a>]) -> Option<Self> {
        match kind {
            ControllerKind::Bas => Some(Walk::Joint {
                search: Search::new(spaces),
                levels: false,
            }),
            ControllerKind::BasLevels => Some(Walk::Joint {
                search: Search::new(spaces),
                levels: true,
            }),
            ControllerKind::BasSequential => Some(Walk::Sequential(SequentialSearch::new(spaces))),
            _ => None,
        }
    }

    /// The search `policy` deploys, from the centre; `None` if it is not BAS.
    pub fn of(policy: &'s Policy<'a>) -> Option<Self> {
        Walk::new(policy.controller(), policy.actions())
    }

    /// Whether every decision is made.
    pub fn done(&self) -> bool {
        match self {
            Walk::Joint { search, .. } => search.done(),
            Walk::Sequential(s) => s.done(),
        }
    }

    /// Decisions made so far.
    pub fn step(&self) -> usize {
        match self {
            Walk::Joint { search, .. } => usize::from(search.step()),
            Walk::Sequential(s) => usize::from(s.step()),
        }
    }

    /// Decisions the whole search makes.
    pub fn steps(&self) -> usize {
        match self {
            Walk::Joint { search, .. } => usize::from(search.steps()),
            Walk::Sequential(s) => usize::from(s.steps()),
        }
    }

    /// Choices of one decision: `2^n` for the joint search, 2 for the sequential one.
    pub fn choices(&self) -> usize {
        match self {
            Walk::Joint { search, .. } => search.choices(),
            Walk::Sequential(_) => 2,
        }
    }

    /// The first value block of the next decision; choice `c` is block `first + c`.
    pub fn first_block(&self) -> usize {
        match self {
            Walk::Joint { search, levels } => {
                if *levels {
                    usize::from(search.step()) * search.choices()
                } else {
                    0
                }
            }
            Walk::Sequential(s) => s.first_block(),
        }
    }

    /// The next decision's allowed choices, as a mask over `0..choices()`; 0 once done.
    pub fn allowed_mask(&self) -> u64 {
        match self {
            Walk::Joint { search, .. } => search.allowed_mask(),
            Walk::Sequential(s) => s.allowed_mask() >> s.first_block(),
        }
    }

    /// Takes choice `c` of the next decision (a choice not allowed does nothing).
    pub fn apply(&mut self, c: usize) {
        if self.allowed_mask() & (1u64 << c.min(63)) == 0 {
            return;
        }
        match self {
            Walk::Joint { search, .. } => search.apply(c),
            Walk::Sequential(s) => s.apply(c == 1),
        }
    }

    /// The action values at the current search point, one per variable.
    pub fn values(&self, out: &mut [f32]) {
        match self {
            Walk::Joint { search, .. } => search.values(out),
            Walk::Sequential(s) => s.values(out),
        }
    }

    /// The number of action variables searched.
    pub fn variables(&self) -> usize {
        match self {
            Walk::Joint { search, .. } => search.points().len(),
            Walk::Sequential(s) => s.points().len(),
        }
    }
}
