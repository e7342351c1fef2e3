#!/usr/bin/env bash
# By hand: build the firmware, run it on QEMU's mps2-an386 (Cortex-M4F), and compare
# every decision with the host runtime, bit for bit (tests/tests/it/firmware_parity.rs).
#   tools/qemu/run-parity.sh            # parity test (fails if QEMU or the target is missing)
#   tools/qemu/run-parity.sh --raw      # only build and run the firmware, print its output
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)

if [ "${1:-}" = "--raw" ]; then
    (cd "$ROOT/firmware" && env -u CARGO_TARGET_DIR cargo build --release)
    ELF="$ROOT/firmware/target/thumbv7em-none-eabihf/release/bas-firmware"
    exec timeout 120 qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none \
        -semihosting-config enable=on,target=native -kernel "$ELF"
fi

cd "$ROOT"
BAS_REQUIRE_QEMU=1 cargo test -p bas-e2e --test it firmware_parity:: -- --nocapture
