#!/usr/bin/env bash
# The bicycle's architecture table (EXPERIMENTS.md, "Bicycle balancing"): one training set
# of 1,000 random episodes on the 4-bit grid, every architecture learned from it through
# `bas-trainer train --spec` and tested for 10 episodes with `firmware-sim run`.
#
#   bash tools/bicycle-arch/run.sh OUT [ROW...]   (rows: see `rows` below; default all)
#
# Prints one markdown row per architecture and keeps every spec, blob and JSON in OUT.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=$1
shift
mkdir -p "$out"
cargo build --release --locked -p bas-trainer -p firmware-sim --quiet
B=target/release/bas-trainer
F=target/release/firmware-sim
specs=bas-trainer/specs

[ -s "$out/bike.csv" ] || $B collect --domain bicycle --episodes 1000 --bits 4 --out "$out/bike.csv" >"$out/collect.log"

# bicycle.toml with its [architecture] and [learner] replaced by the given TOML.
arch_spec() { # name, toml
    sed '/^\[architecture\]/,$d' "$specs/bicycle.toml" >"$out/$1.toml"
    printf '%s\n' "$2" >>"$out/$1.toml"
}
lspi='[learner]
kind = "lspi"
iterations = 20'
# Lagoudakis & Parr (2003)'s balancing basis: their 20 riding terms without the 6 of the
# heading psi. Exponents of (omega, omega_dot, theta, theta_dot, torque, displacement).
lp_terms='terms = [
    [0,0,0,0,0,0], [1,0,0,0,0,0], [0,1,0,0,0,0], [2,0,0,0,0,0], [0,2,0,0,0,0],
    [1,1,0,0,0,0], [0,0,1,0,0,0], [0,0,0,1,0,0], [0,0,2,0,0,0], [0,0,0,2,0,0],
    [0,0,1,1,0,0], [1,0,1,0,0,0], [1,0,2,0,0,0], [2,0,1,0,0,0],
]'
arch_spec poly2 "$(printf '[architecture]\nkind = "polynomial"\ndegree = 2\n\n%s' "$lspi")"
arch_spec poly3 "$(printf '[architecture]\nkind = "polynomial"\ndegree = 3\n\n%s' "$lspi")"
arch_spec poly4 "$(printf '[architecture]\nkind = "polynomial"\ndegree = 4\n\n%s' "$lspi")"
arch_spec lp "$(printf '[architecture]\nkind = "polynomial"\n%s\n\n%s' "$lp_terms" "$lspi")"

# name | spec | train flags
rows=(
    "grid-d3-098|$specs/bicycle.toml|--controller discrete:3"
    "grid-d3-09|$specs/bicycle.toml|--controller discrete:3 --gamma 0.9"
    "poly2-bas|$out/poly2.toml|--controller bas"
    "poly2-seq|$out/poly2.toml|--controller bas-seq"
    "poly2-d3|$out/poly2.toml|--controller discrete:3"
    "poly3-d3|$out/poly3.toml|--controller discrete:3"
    "poly4-d3|$out/poly4.toml|--controller discrete:3"
    "lp-d3-08|$out/lp.toml|--controller discrete:3 --gamma 0.8"
    "lp-d3-098|$out/lp.toml|--controller discrete:3"
    "trees50-d3|$specs/bicycle-trees.toml|--fqi-iterations 50"
    "trees150-d3|$specs/bicycle-trees.toml|--fqi-iterations 150"
)
want=" $* "
echo "| row | train flags | train s | mean steps | balanced | mean abs T | mean abs d (cm) |"
echo "|---|---|---:|---:|---:|---:|---:|"
for r in "${rows[@]}"; do
    IFS='|' read -r name spec flags <<<"$r"
    [ $# -gt 0 ] && [[ "$want" != *" $name "* ]] && continue
    s=$SECONDS
    # shellcheck disable=SC2086
    $B train --spec "$spec" --samples "$out/bike.csv" $flags --out "$out/$name.bas" >"$out/$name.train.log" 2>&1
    t=$((SECONDS - s))
    $F run --policy "$out/$name.bas" --episodes 10 --json >"$out/$name.json"
    python3 - "$out/$name.json" "$name" "$flags" "$t" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
ok = sum(e["success"] for e in r["per_episode"])
t, d = r["mean_abs_action"]
print(f"| {sys.argv[2]} | `{sys.argv[3]}` | {sys.argv[4]} | {r['mean_steps']:.0f} | {ok} of {r['episodes']} | {t:.2f} | {100 * d:.2f} |")
PY
done
