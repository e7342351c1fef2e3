#!/usr/bin/env bash
# Instructions per decision of the C firmware (bas-capi/firmware, bas_decide_dwt) against
# the Rust firmware (firmware/, Controller::decide), every manifest blob, counted exactly
# with the TCG plugin tools/qemu/insn_count.c on QEMU's mps2-an386; and both firmwares'
# flash with and without the decision code. A table for BENCHMARKS.md:
#   tools/capi/bench.sh > /tmp/capi-bench.md
# Needs tools/qemu/setup.sh. Takes a few minutes (four firmware builds, two counted runs).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
BAS_REQUIRE_QEMU=1 cargo test -p bas-e2e --test it \
    firmware_parity::c_firmware_instruction_counts -- --ignored --nocapture --test-threads=1 2>/dev/null \
    | sed -n '/^Instructions per/,/^END-OF-BENCH/p' | sed '$d'
