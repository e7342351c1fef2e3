#!/usr/bin/env bash
# CI for the Python package: the README's "Python" commands as written (a venv, `pip
# install ./bas-python`, pytest), in a venv under target/ so that nothing outside the
# checkout changes. pip brings maturin, numpy, pytest, gymnasium, pandas and minari (with
# h5py and pillow, which its datasets need) from PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."

step="start"
trap 'echo "bas-python/ci.sh FAILED at: $step" >&2' ERR

venv="${CARGO_TARGET_DIR:-target}/bas-python-venv"
step="venv at $venv"
python3 -m venv "$venv"
# shellcheck disable=SC1091
. "$venv/bin/activate"
python -m pip install --quiet --upgrade pip

step="pip install ./bas-python (a release build of the extension)"
start=$SECONDS
pip install --quiet ./bas-python pytest gymnasium pandas "minari[hdf5]" pillow tqdm
echo "pip install ./bas-python: $((SECONDS - start)) s"

step="pytest bas-python/tests"
python -m pytest -q bas-python/tests

step="examples/python/pendulum.py at its small size"
python examples/python/pendulum.py --small --out "$venv/example"

step="done"
echo "bas-python/ci.sh: Python package OK"
