#!/usr/bin/env bash
# Instruction counts (exact, with the TCG plugin insn_count.c), footprint, peak stack and
# the cost-model comparison on QEMU's mps2-an386, as tables for BENCHMARKS.md.
#   tools/qemu/bench.sh > /tmp/bench.md
# Needs tools/qemu/setup.sh and a C compiler. Takes a few minutes (two firmware builds
# and about 2e8 emulated instructions).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
BAS_REQUIRE_QEMU=1 cargo test -p bas-e2e --test it \
    firmware_parity::firmware_instruction_counts -- --ignored --nocapture --test-threads=1 2>/dev/null \
    | sed -n '/^QEMU /,/^END-OF-BENCH/p' | sed '$d'
