"""Pendulum-v1 from Python, end to end: log random episodes on the policy's action grid,
check their coverage, train a BAS policy, evaluate it in Gymnasium, and export the blob
and a C header for the firmware.

    python examples/python/pendulum.py           # 150 episodes, 100 evaluations: -185.2
    python examples/python/pendulum.py --small   # the CI's size, 30 and 20: -673.2

Needs `pip install ./bas-python gymnasium`. Every random draw is seeded: the same
arguments give the same blob. The spec is the swing-up example's
(bas-trainer/examples/swing_up/swing-up.toml): Gymnasium's own observation.
"""

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym

import bas
import bas.gym

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "bas-trainer/examples/swing_up/swing-up.toml"


class RandomTorques:
    """The baseline: uniformly random torques (the action space's sampler, seeded)."""

    def __init__(self, space, seed):
        self.space = space
        space.seed(seed)

    def decide(self, state):
        return self.space.sample()

    def reset(self):
        pass


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=150, help="random episodes to log")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--small", action="store_true", help="30 episodes, 20 evaluations (CI)")
    p.add_argument("--floor", type=float, default=None,
                   help="fail unless the mean return is above this [default: none; "
                        "--small: -900; random torques score -1,176]")
    p.add_argument("--out", type=Path, default=Path("pendulum-py"),
                   help="folder for the blob and the header [default: pendulum-py]")
    a = p.parse_args(argv)
    if a.small:
        a.episodes, a.eval_episodes = 30, 20
        a.floor = -900.0 if a.floor is None else a.floor

    problem = bas.Problem.load(SPEC)
    env = gym.make("Pendulum-v1")

    # 1. Log: random torques on the 8-bit grid BAS resolves, from Gymnasium's own reset.
    data = bas.gym.collect(env, problem, episodes=a.episodes, seed=a.seed)
    # 2. Check: does the data cover the spec's box?
    report = bas.check(problem, data)
    cov = report["coverage"]
    print(f"logged {cov['rows']} transitions in {cov['episodes']} episodes")
    for w in report["warnings"]:
        print(f"warning: {w}")
    # 3. Train.
    start = time.time()
    policy = bas.train(problem, data)
    print(f"trained in {time.time() - start:.0f} s: {policy}")
    # 4. Evaluate in Gymnasium, from its own reset, on seeds the log did not use.
    r = bas.gym.evaluate(policy, env, episodes=a.eval_episodes, seed=10_000 + a.seed)
    base = bas.gym.evaluate(RandomTorques(env.action_space, 0), env,
                            episodes=a.eval_episodes, seed=10_000 + a.seed)
    for who, x in (("the policy", r), ("random torques", base)):
        lo, hi = x["ci95"]
        print(f"{who}: mean return over {x['episodes']} episodes {x['mean_return']:.1f} "
              f"(95% CI {lo:.1f} to {hi:.1f})")
    # 5. Export for the firmware.
    a.out.mkdir(parents=True, exist_ok=True)
    policy.save(a.out / "pendulum.bas")
    (a.out / "pendulum.h").write_text(policy.c_header("pendulum", source="pendulum.bas"))
    info = policy.info
    print(f"wrote {a.out / 'pendulum.bas'} ({info['blob_bytes']} bytes, "
          f"{info['full_decision_cycles']} modelled Cortex-M4F cycles per decision) "
          f"and {a.out / 'pendulum.h'}")
    if a.floor is not None and not r["mean_return"] > a.floor:
        print(f"error: mean return {r['mean_return']:.1f} is not above the floor {a.floor}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
