#!/usr/bin/env bash
# Extra-Trees fits, ours against scikit-learn's, on the same data (BENCHMARKS.md, "Against
# scikit-learn"). Installs scikit-learn into a venv under target/ (PyPI).
#   bash tools/sklearn/compare.sh [rows] [fits] [trees]
set -euo pipefail
cd "$(dirname "$0")/../.."
rows=${1:-54496} fits=${2:-16} trees=${3:-10}
dir=target/sklearn-compare
venv=target/sklearn-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet scikit-learn numpy
cargo run --release --quiet -p bas-trainer --example extra_trees_fits -- "$dir" "$rows" "$fits" "$trees"
"$venv/bin/python" tools/sklearn/compare.py "$dir" "$rows" "$fits" "$trees"
