"""Gymnasium helpers: log random episodes on a problem's action grid, and evaluate a
policy over N episodes with a mean return and its 95% confidence interval.

Every random draw comes from generators seeded by `seed`: the same call gives the same
arrays. Needs `gymnasium` (`pip install gymnasium`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from . import DataError, Policy, Problem

Transform = Callable[[np.ndarray], np.ndarray]


def angle_from_cos_sin(obs: np.ndarray, pairs: int = 1) -> np.ndarray:
    """The first `pairs` (cos a, sin a) of an observation as angles atan2(sin, cos) in
    [-pi, pi], the rest kept: Pendulum-v1's (cos, sin, theta_dot) -> (theta, theta_dot)."""
    obs = np.asarray(obs, dtype=np.float64).ravel()
    angles = np.arctan2(obs[1:2 * pairs:2], obs[0:2 * pairs:2])
    return np.concatenate([angles, obs[2 * pairs:]])


def _seeds(seed: int, n: int) -> list:
    # Independent streams: one integer for the env, the start box and the actions would
    # make them draw the very same numbers.
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def _state(obs: Any, transform: Optional[Transform]) -> np.ndarray:
    x = np.asarray(obs, dtype=np.float64).ravel()
    return x if transform is None else np.asarray(transform(x), dtype=np.float64).ravel()


def _start(env: Any, box: Optional[Tuple[Sequence[float], Sequence[float]]], rng) -> Any:
    """Sets the unwrapped env's `state` uniformly in `box` (classic-control environments
    keep one) and returns the observation it would have produced there."""
    u = env.unwrapped
    if not hasattr(u, "state"):
        raise DataError(f"start_box: {env.spec.id if env.spec else env} keeps no `state` "
                        "on its unwrapped env (only classic-control environments do)")
    current = np.asarray(u.state)
    low, high = (np.asarray(b, dtype=np.float64) for b in box)
    if low.shape != current.shape or high.shape != current.shape:
        raise DataError(f"start_box has {low.size} interval(s) but the state has "
                        f"{current.size} variables")
    u.state = rng.uniform(low, high).astype(current.dtype)
    for name in ("_get_obs", "_get_ob"):
        if hasattr(u, name):
            return getattr(u, name)()
    return np.array(u.state, dtype=env.observation_space.dtype)


def collect(
    env: Any,
    problem: Problem,
    episodes: int,
    seed: int = 0,
    start_box: Optional[Tuple[Sequence[float], Sequence[float]]] = None,
    transform: Optional[Transform] = None,
    max_steps: Optional[int] = None,
) -> Dict[str, np.ndarray]:
    """Random episodes of `env`, each action drawn uniformly from `problem`'s action set
    (the grid a BAS search resolves, or a discrete controller's list), as `bas.train`
    reads them: observations, actions, rewards, next_observations, terminated,
    truncated, episode_ids.

    Episodes start from the environment's own reset, or uniformly in `start_box` (low,
    high) over `env.unwrapped.state`. `transform` maps an observation to the problem's
    state (see `angle_from_cos_sin`). `max_steps` cuts an episode (marked truncated)."""
    if episodes < 1:
        raise DataError(f"episodes = {episodes}: expected at least 1")
    kind, values = problem.action_set()
    env_seed, box_seed, action_seed = _seeds(seed, 3)
    box_rng = np.random.default_rng(box_seed)
    act_rng = np.random.default_rng(action_seed)
    shape = env.action_space.shape
    out: Dict[str, list] = {k: [] for k in (
        "observations", "actions", "rewards", "next_observations", "terminated",
        "truncated", "episode_ids")}
    for e in range(episodes):
        obs, _ = env.reset(seed=env_seed + e)
        if start_box is not None:
            obs = _start(env, start_box, box_rng)
        s = _state(obs, transform)
        t = 0
        while True:
            if kind == "grid":
                a = np.array([v[act_rng.integers(len(v))] for v in values])
            else:
                a = np.array(values[act_rng.integers(len(values))])
            obs, reward, terminated, truncated, _ = env.step(a.astype(env.action_space.dtype).reshape(shape))
            t += 1
            truncated = bool(truncated) or (max_steps is not None and t >= max_steps)
            s2 = _state(obs, transform)
            for k, v in (("observations", s), ("actions", a), ("rewards", float(reward)),
                         ("next_observations", s2), ("terminated", bool(terminated)),
                         ("truncated", bool(truncated) and not terminated),
                         ("episode_ids", e)):
                out[k].append(v)
            s = s2
            if terminated or truncated:
                break
    return {k: np.asarray(v, dtype=np.float64 if k != "episode_ids" else np.int64)
            for k, v in out.items()}


def _t975(df: int) -> float:
    """97.5% quantile of Student's t: the table to 30 degrees of freedom, then the
    Cornish-Fisher expansion (error below 1e-4)."""
    table = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201,
             2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074,
             2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]
    if df <= 30:
        return table[df - 1]
    z = 1.959963984540054
    return (z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)
            + (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / (384 * df ** 3))


def evaluate(
    policy: Policy,
    env: Any,
    episodes: int = 100,
    seed: int = 0,
    transform: Optional[Transform] = None,
    budget_cycles: Optional[int] = None,
) -> Dict[str, Any]:
    """Runs `policy` for `episodes` episodes of `env` from its own reset (seeds `seed`,
    `seed + 1`, ...): {"episodes", "returns", "mean_return", "ci95" (low, high; Student's
    t), "ci95_half_width", "mean_length", "decisions", "truncated_decisions"}."""
    if episodes < 1:
        raise DataError(f"episodes = {episodes}: expected at least 1")
    returns, lengths, cut = [], [], 0
    low, high = env.action_space.low, env.action_space.high
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        policy.reset()
        total, t = 0.0, 0
        while True:
            s = _state(obs, transform)
            if budget_cycles is None:
                a = policy.decide(s)
            else:
                a, _, truncated_decision = policy.decide(s, budget_cycles)
                cut += int(truncated_decision)
            a = np.clip(a, low, high).astype(env.action_space.dtype).reshape(env.action_space.shape)
            obs, reward, terminated, truncated, _ = env.step(a)
            total += float(reward)
            t += 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(t)
    r = np.asarray(returns)
    mean = float(r.mean())
    half = _t975(r.size - 1) * float(r.std(ddof=1)) / math.sqrt(r.size) if r.size > 1 else math.inf
    return {
        "episodes": episodes,
        "returns": returns,
        "mean_return": mean,
        "ci95": (mean - half, mean + half),
        "ci95_half_width": half,
        "mean_length": float(np.mean(lengths)),
        "decisions": int(sum(lengths)),
        "truncated_decisions": cut,
    }
