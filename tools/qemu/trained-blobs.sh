#!/usr/bin/env bash
# Writes the trainer-produced policy blobs the firmware embeds (origin `trainer` in
# firmware/blobs/manifest.txt): the same commands a user would run, with fixed seeds, so
# the files are reproducible byte for byte.
#
#   tools/qemu/trained-blobs.sh [path/to/bas-trainer]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="${1:-}"
if [ -z "$bin" ]; then
    (cd "$root" && cargo build --release -p bas-trainer >&2)
    bin="$root/target/release/bas-trainer"
fi
out="$root/firmware/blobs"
t() { "$bin" train --seed 1 "$@"; }
t --domain pendulum --algo lspi --controller bas --bits 8 --episodes 1000 --out "$out/trained-pendulum-bas8-exact.bas"
t --domain pendulum --algo lspi --controller bas --bits 8 --kernel fast --episodes 1000 --out "$out/trained-pendulum-bas8-fast.bas"
t --domain pendulum --algo lspi --controller bas --bits 16 --episodes 1000 --out "$out/trained-pendulum-bas16-exact.bas"
t --domain pendulum --algo lspi --controller discrete:3 --episodes 1000 --out "$out/trained-pendulum-discrete3.bas"
t --domain pendulum --algo lspi --controller exhaustive:256 --episodes 1000 --max-iterations 8 --out "$out/trained-pendulum-exhaustive256.bas"
t --domain pendulum --algo lspi --controller aam --episodes 1000 --out "$out/trained-pendulum-aam8.bas"
t --domain double-integrator --algo lspi --controller bas --bits 8 --episodes 300 --out "$out/trained-double-integrator-bas8.bas"
t --domain car-on-hill --period 0.5 --algo fqi-trees --controller bas --bits 6 --trees 10 --fqi-iterations 40 --episodes 300 --out "$out/trained-car-trees-bas6.bas"
ls -l "$out"/trained-*.bas
# The pendulum episode's states come from the trained 8-bit policy: regenerate them.
(cd "$root" && BAS_BLESS=1 cargo test -q -p bas-e2e --test it firmware_parity::generated_firmware_blobs_are_current >&2)
