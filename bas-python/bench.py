"""Decisions per second from Python: `bas.Policy.decide` one state at a time, a batch of
states per call, and the `firmware-sim serve` pipe (tools/gym/evaluate.py's client) for
the same policy and states. The numbers go in BENCHMARKS.md ("Python").

    cargo build --release -p firmware-sim
    python bas-python/bench.py [--policy BLOB] [--firmware-sim PATH]
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import bas

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools/gym"))
sys.dont_write_bytecode = True  # Importing evaluate must not leave __pycache__ in the tree.
from evaluate import Server  # noqa: E402  (the pipe client the Gymnasium tools use)


def rate(n, seconds):
    return f"{n / seconds:,.0f} decisions/s ({1e6 * seconds / n:.2f} µs each)"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default=str(REPO / "firmware/blobs/trained-pendulum-bas8-exact.bas"))
    p.add_argument("--firmware-sim", default=os.path.join(
        os.environ.get("CARGO_TARGET_DIR", REPO / "target"), "release", "firmware-sim"))
    p.add_argument("--single", type=int, default=20_000, help="single decisions to time")
    p.add_argument("--batch", type=int, default=100_000, help="states in the batch")
    p.add_argument("--serve", type=int, default=5_000, help="round trips to time")
    a = p.parse_args()
    policy = bas.Policy.load(a.policy)
    rng = np.random.default_rng(1)
    states = rng.uniform(-1, 1, size=(a.batch, policy.state_dim)).astype(np.float32)
    print(f"{a.policy}: {policy}")

    one = states[: a.single]
    start = time.perf_counter()
    for s in one:
        policy.decide(s)
    print(f"decide, one float32 state per call: {rate(len(one), time.perf_counter() - start)}")

    start = time.perf_counter()
    policy.decide(states)
    print(f"decide, a batch of {a.batch:,} states: {rate(a.batch, time.perf_counter() - start)}")

    server = Server([a.firmware_sim], a.policy, None)
    lines = [",".join(repr(float(x)) for x in s) for s in states[: a.serve]]
    for line in lines:
        server.ask(line)
    server.close()
    print(f"firmware-sim serve, one line per round trip: {rate(server.round_trips, server.seconds)}")


if __name__ == "__main__":
    main()
