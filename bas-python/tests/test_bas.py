"""The `bas` package against the Rust programs it wraps: decisions equal to `firmware-sim
decide`, training equal to `bas-trainer train`, C headers equal to `bas-trainer export
--c`, typed errors with the CLI's messages, and the Gymnasium helpers on Pendulum-v1.

The programs are built by `cargo build` in debug (what `cargo test` already built);
BAS_FIRMWARE_SIM and BAS_TRAINER name other binaries."""

import inspect
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import bas
import bas.gym

REPO = Path(__file__).resolve().parents[2]
BLOB = REPO / "firmware/blobs/trained-pendulum-bas8-exact.bas"
SWING_UP = Path(__file__).resolve().parent / "small-swing-up.toml"


def binary(package, env):
    if os.environ.get(env):
        return os.environ[env]
    subprocess.run(["cargo", "build", "--quiet", "--locked", "-p", package], cwd=REPO, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return str(target / "debug" / package)


@pytest.fixture(scope="session")
def firmware_sim():
    return binary("firmware-sim", "BAS_FIRMWARE_SIM")


@pytest.fixture(scope="session")
def trainer():
    return binary("bas-trainer", "BAS_TRAINER")


@pytest.fixture(scope="session")
def problem():
    return bas.Problem.load(SWING_UP)


@pytest.fixture(scope="session")
def pendulum_data(problem):
    gym = pytest.importorskip("gymnasium")
    env = gym.make("Pendulum-v1")
    return bas.gym.collect(env, problem, episodes=4, seed=5, max_steps=40)


def write_csv(path, problem, data):
    """The arrays as a logger would write them: repr of each float (round trip exact)."""
    lines = [",".join(problem.columns())]
    for i in range(len(data["rewards"])):
        row = ([int(data["episode_ids"][i])] + list(data["observations"][i])
               + list(data["actions"][i]) + [data["rewards"][i]]
               + list(data["next_observations"][i])
               + [int(data["terminated"][i]), int(data["truncated"][i])])
        lines.append(",".join(x if isinstance(x, str) else repr(x if isinstance(x, int) else float(x))
                              for x in row))
    Path(path).write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------- deciding


def decide_cli(firmware_sim, tmp_path, states, budget=None):
    csv = tmp_path / "states.csv"
    csv.write_text("s0,s1\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in states))
    cmd = [firmware_sim, "decide", "--policy", str(BLOB), "--states", str(csv)]
    if budget is not None:
        cmd += ["--budget-cycles", str(budget)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()
    rows = [line.split(",") for line in out[1:]]
    return (np.array([np.float32(r[2]) for r in rows]), np.array([int(r[3]) for r in rows]))


@pytest.mark.parametrize("budget", [None, 10_000])
def test_decisions_equal_firmware_sim_bit_for_bit(firmware_sim, tmp_path, budget):
    rng = np.random.default_rng(3)
    # Beyond the pendulum's normalisation box too, where the basis saturates.
    states = rng.uniform([-2.0, -8.0], [2.0, 8.0], size=(10_000, 2)).astype(np.float32)
    want_actions, want_bits = decide_cli(firmware_sim, tmp_path, states, budget)
    policy = bas.Policy.load(BLOB)
    if budget is None:
        actions = policy.decide(states)
        bits = None
    else:
        actions, bits, truncated = policy.decide(states, budget)
        assert np.array_equal(bits, want_bits)
        assert truncated.all() and (bits < 8).all(), "the budget allows fewer than 8 queries"
    assert actions.shape == (10_000, 1) and actions.dtype == np.float32
    assert np.array_equal(actions[:, 0].view(np.uint32), want_actions.view(np.uint32))
    # One state at a time, and float64 input (rounded to float32 as the firmware does),
    # decide the same.
    for i in range(0, 10_000, 97):
        one = policy.decide(states[i].astype(np.float64), budget)
        if budget is not None:
            one, one_bits, _ = one
            assert one_bits == want_bits[i]
        assert one.shape == (1,) and one.view(np.uint32)[0] == want_actions.view(np.uint32)[i]
    # Two queries (the budget) resolve 2 bits: 4 actions; eight resolve many more.
    assert len(set(want_actions.tolist())) >= (10 if budget is None else 4), "too few actions to test"


def test_predict_is_shaped_as_stable_baselines3(problem):
    policy = bas.Policy.load(BLOB)
    params = list(inspect.signature(policy.predict).parameters)
    assert params == ["observation", "state", "episode_start", "deterministic"]
    obs = np.array([[0.1, 0.0], [-0.3, 1.0]], dtype=np.float32)
    actions, state = policy.predict(obs, state=None, episode_start=np.array([True, False]))
    assert state is None and actions.shape == (2, 1)
    assert np.array_equal(actions, policy.decide(obs))
    try:
        from stable_baselines3.common.evaluation import evaluate_policy  # noqa: F401
    except ImportError:
        return  # SB3 is not installed here: the signature above is what it calls.


def test_info_and_c_header_equal_the_cli(trainer, problem, tmp_path):
    policy = bas.Policy.load(BLOB)
    info = policy.info
    assert (info["state_dim"], info["action_dim"], info["blob_bytes"]) == (2, 1, 335)
    assert info["full_decision_cycles"] == 28600 and info["query_cycles"] == 3326
    assert info["actions"][0]["range"] == [-50.0, 50.0] and info["actions"][0]["bits"] == 8
    assert policy.to_bytes() == BLOB.read_bytes()
    out = tmp_path / "pend.h"
    subprocess.run([trainer, "export", "--c", str(BLOB), "--name", "pend", "--out", str(out)],
                   check=True, capture_output=True)
    assert policy.c_header("pend", source=BLOB.name) == out.read_text()


# ------------------------------------------------------------------------- training


def test_arrays_dataframe_and_csv_train_the_cli_blob(trainer, problem, pendulum_data, tmp_path):
    csv = tmp_path / "pendulum.csv"
    write_csv(csv, problem, pendulum_data)
    out = tmp_path / "cli.bas"
    subprocess.run([trainer, "train", "--spec", str(SWING_UP), "--samples", str(csv),
                    "--out", str(out)], check=True, capture_output=True)
    cli = out.read_bytes()
    calls = []
    from_arrays = bas.train(problem, pendulum_data, progress=lambda d, t: calls.append((d, t)))
    assert from_arrays.to_bytes() == cli
    assert calls[0][0] == 0 and calls[-1][0] == calls[-1][1] > 0, calls
    assert bas.train(problem, csv).to_bytes() == cli
    pd = pytest.importorskip("pandas")
    frame = pd.read_csv(csv)
    assert bas.train(problem, frame).to_bytes() == cli
    assert from_arrays.report["report"]["transitions"] == len(pendulum_data["rewards"])
    # With the spec, the header names the variables, units and bounds as the CLI's does.
    header = tmp_path / "swing.h"
    subprocess.run([trainer, "export", "--c", str(out), "--spec", str(SWING_UP), "--name",
                    "swing", "--out", str(header)], check=True, capture_output=True)
    assert from_arrays.c_header("swing", source="cli.bas") == header.read_text()
    assert "theta_dot" in header.read_text()


def test_check_reports_coverage_as_the_cli(trainer, problem, pendulum_data, tmp_path):
    import json

    csv = tmp_path / "pendulum.csv"
    write_csv(csv, problem, pendulum_data)
    cli = subprocess.run([trainer, "check", "--spec", str(SWING_UP), "--samples", str(csv),
                          "--json"], check=True, capture_output=True, text=True).stdout
    report = bas.check(problem, pendulum_data)
    cli = json.loads(cli)
    assert report["coverage"] == cli["coverage"]
    assert report["coverage"]["rows"] == 160 and report["coverage"]["episodes"] == 4
    assert report["coverage"]["truncated"] == 4


# ------------------------------------------------------------------------- errors


def cli_error(trainer, args):
    r = subprocess.run([trainer, *args], capture_output=True, text=True)
    assert r.returncode != 0
    return r.stderr.strip().splitlines()[0].removeprefix("error: ")


def test_bad_input_raises_typed_errors_and_leaves_no_file(trainer, problem, pendulum_data,
                                                          tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    policy = bas.Policy.load(BLOB)
    assert issubclass(bas.SpecError, bas.BasError) and issubclass(bas.DecideError, bas.BasError)
    with pytest.raises(bas.DecideError, match=r"shape \(3,\)"):
        policy.decide(np.zeros(3))
    with pytest.raises(bas.DecideError, match=r"shape \(4, 1\)"):
        policy.decide(np.zeros((4, 1)))
    with pytest.raises(bas.DecideError, match="state 1: decision: state contains NaN"):
        policy.decide(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(bas.DecideError, match="^decision: state contains NaN or an infinite value$"):
        policy.decide(np.array([np.inf, 0.0]))
    blob = BLOB.read_bytes()
    with pytest.raises(bas.BlobError, match="^policy blob is truncated$"):
        bas.Policy.from_bytes(blob[:3])
    bad = bytearray(blob)
    bad[40] ^= 1
    with pytest.raises(bas.BlobError, match="checksum"):
        bas.Policy.from_bytes(bytes(bad))
    with pytest.raises(bas.SpecError, match=r"states\[0\].bounds: \[1, -1\] is not allowed"):
        bas.Problem.from_toml(SWING_UP.read_text().replace("bounds = [-1.0, 1.0]",
                                                            "bounds = [1.0, -1.0]", 1))
    with pytest.raises(bas.SpecError):
        bas.Problem.from_toml("name = [")

    # Arrays: the wrong shape, NaN, an unknown key, an action outside the spec's range.
    with pytest.raises(bas.DataError, match=r"observations has shape \(160, 2\)"):
        bas.train(problem, {**pendulum_data, "observations": pendulum_data["observations"][:, :2]})
    nan = pendulum_data["rewards"].copy()
    nan[7] = np.nan
    with pytest.raises(bas.DataError, match=r"^arrays: line 9, column 6 \(reward\): 'NaN' is not finite$"):
        bas.train(problem, {**pendulum_data, "rewards": nan})
    with pytest.raises(bas.DataError, match="unknown key 'obs'"):
        bas.check(problem, {**pendulum_data, "obs": pendulum_data["observations"]})
    wide = pendulum_data["actions"] * 2
    with pytest.raises(bas.DataError, match=r"outside the spec's range \[-2, 2\]"):
        bas.train(problem, {**pendulum_data, "actions": wide})

    # A table without a column: the CLI's message for the same CSV, its source named.
    csv = tmp_path / "data.csv"
    write_csv(csv, problem, pendulum_data)
    pd = pytest.importorskip("pandas")
    frame = pd.read_csv(csv).drop(columns=["theta_dot"])
    frame.to_csv(csv, index=False)
    want = cli_error(trainer, ["check", "--spec", str(SWING_UP), "--samples", str(csv)])
    with pytest.raises(bas.DataError) as e:
        bas.train(problem, frame)
    assert str(e.value) == want.replace(str(csv), "DataFrame")
    with pytest.raises(bas.DataError) as e:
        bas.check(problem, str(csv))
    assert str(e.value) == want

    with pytest.raises(FileNotFoundError):
        bas.Policy.load(tmp_path / "missing.bas")
    with pytest.raises(FileNotFoundError):
        policy.save(tmp_path / "no-such-folder" / "p.bas")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv"], "a file was left behind"
    policy.save(tmp_path / "p.bas")
    assert (tmp_path / "p.bas").read_bytes() == blob
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv", "p.bas"]


# ------------------------------------------------------------------------- Gymnasium


def test_gym_helpers_on_pendulum(problem, pendulum_data):
    gym = pytest.importorskip("gymnasium")
    env = gym.make("Pendulum-v1")
    again = bas.gym.collect(env, problem, episodes=4, seed=5, max_steps=40)
    for k, v in pendulum_data.items():
        assert np.array_equal(v, again[k]), k
    d = pendulum_data
    assert d["observations"].shape == (160, 3) and d["actions"].shape == (160, 1)
    # Rows chain into episodes, and each episode's last row is truncated.
    same = d["episode_ids"][1:] == d["episode_ids"][:-1]
    assert np.array_equal(d["next_observations"][:-1][same], d["observations"][1:][same])
    assert np.array_equal(np.flatnonzero(d["truncated"]), [39, 79, 119, 159])
    grid = set(problem.action_set()[1][0])
    assert set(d["actions"][:, 0]) <= grid and len(set(d["actions"][:, 0])) > 50

    boxed = bas.gym.collect(env, problem, episodes=5, seed=2, max_steps=1,
                            start_box=([-0.1, -0.2], [0.1, 0.2]),
                            transform=bas.gym.angle_from_cos_sin)
    assert boxed["observations"].shape == (5, 2)
    assert (np.abs(boxed["observations"]) <= [0.1 + 1e-6, 0.2 + 1e-6]).all()

    policy = bas.train(problem, d)
    r = bas.gym.evaluate(policy, env, episodes=3, seed=100)
    assert r["episodes"] == 3 and r["decisions"] == 600 and len(r["returns"]) == 3
    lo, hi = r["ci95"]
    assert lo < r["mean_return"] < hi and np.isfinite(r["ci95_half_width"])
    assert r["mean_return"] == pytest.approx(np.mean(r["returns"]))


def test_minari_dataset_trains_as_its_arrays(problem, tmp_path, monkeypatch):
    gym = pytest.importorskip("gymnasium")
    minari = pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    env = gym.make("Pendulum-v1", max_episode_steps=30)
    env.action_space.seed(4)
    buffers = []
    for e in range(3):
        obs, _ = env.reset(seed=40 + e)
        ep = {k: [] for k in ("observations", "actions", "rewards", "terminations", "truncations")}
        ep["observations"].append(obs)
        while True:
            a = env.action_space.sample()
            obs, r, terminated, truncated, _ = env.step(a)
            for k, v in (("observations", obs), ("actions", a), ("rewards", r),
                         ("terminations", terminated), ("truncations", truncated)):
                ep[k].append(v)
            if terminated or truncated:
                break
        buffers.append({k: np.asarray(v) for k, v in ep.items()})
    from minari.data_collector import EpisodeBuffer

    episodes = [EpisodeBuffer(id=i, **b) for i, b in enumerate(buffers)]
    dataset = minari.create_dataset_from_buffers(
        "bas-test/pendulum-v0", episodes, env=env, algorithm_name="random", author="bas tests",
        author_email="-", description="3 random episodes", code_permalink="-")
    # The same episodes as arrays, by hand: s from observations[:-1], s' from [1:].
    arrays = {
        "observations": np.concatenate([b["observations"][:-1] for b in buffers]),
        "next_observations": np.concatenate([b["observations"][1:] for b in buffers]),
        "actions": np.concatenate([b["actions"] for b in buffers]),
        "rewards": np.concatenate([b["rewards"] for b in buffers]),
        "terminated": np.concatenate([b["terminations"] for b in buffers]),
        "truncated": np.concatenate([b["truncations"] for b in buffers]),
    }
    report = bas.check(problem, dataset)
    assert report["coverage"]["rows"] == 90 and report["coverage"]["episodes"] == 3
    assert report["coverage"]["truncated"] == 3
    assert bas.train(problem, dataset).to_bytes() == bas.train(problem, arrays).to_bytes()


def test_a_tqdm_bar_follows_training(problem, pendulum_data):
    tqdm = pytest.importorskip("tqdm")
    import io

    bar = tqdm.tqdm(file=io.StringIO())  # a disabled bar would not count
    policy = bas.train(problem, pendulum_data, progress=bar)
    # LSPI's iterations are the units: the bar ends full.
    iterations = policy.report["report"]["lspi"]["iterations"]
    assert bar.total == 5 and bar.n == iterations > 0
    with pytest.raises(TypeError, match="progress"):
        bas.train(problem, pendulum_data, progress=42)
