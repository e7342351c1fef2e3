#!/usr/bin/env bash
# CI for bas-capi, the C API (for .ci/run): the header is current and strict C, the host C
# test against the Rust runtime, the link-time panic check of the C entry points on the
# target (and its selftest), lints and docs of the crate, and the C firmware on QEMU's
# mps2-an386 against the host and the Rust firmware, bit for bit.
#   tools/capi/ci.sh
# With --target-only (what .ci/run passes), only what the workspace's host sections do not
# already cover: the thumbv7em lints and the panic check. .ci/run's format, clippy, docs
# and test sections (with BAS_REQUIRE_CC, BAS_REQUIRE_ARM_GCC and BAS_REQUIRE_QEMU set)
# run the rest, and building bas-capi's and bas-e2e's tests again alone costs minutes.
# Installs what it needs through tools/qemu/setup.sh (QEMU, the Rust target,
# arm-none-eabi-gcc and newlib, cc) and fails, rather than skips, when anything is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."

section() { printf '\n=== capi: %s ===\n' "$*"; }
host=1
case "${1:-}" in
--target-only) host=0 ;;
"") ;;
*) echo "usage: tools/capi/ci.sh [--target-only]" >&2; exit 2 ;;
esac

section "tools"
bash tools/qemu/setup.sh
export BAS_REQUIRE_CC=1 BAS_REQUIRE_ARM_GCC=1 BAS_REQUIRE_QEMU=1

section "lints and docs"
if [ "$host" = 1 ]; then
    cargo fmt -p bas-capi -- --check
    cargo clippy -p bas-capi --all-targets --locked -- -D warnings
    RUSTDOCFLAGS="-D warnings" cargo doc -p bas-capi --no-deps --locked
fi
cargo clippy -p bas-capi --target thumbv7em-none-eabihf --locked -- -D warnings

if [ "$host" = 1 ]; then
    section "header current and strict C, host C test, codes against the runtime's Error"
    cargo test -p bas-capi --locked
fi

section "panic-freedom of the C entry points on thumbv7em-none-eabihf"
bash tools/panic-check/check.sh --capi
bash tools/panic-check/check.sh --capi-selftest

if [ "$host" = 1 ]; then
    section "C firmware on QEMU mps2-an386: parity with the host and the Rust firmware"
    # Builds the thumbv7em staticlib (cargo rustc --crate-type staticlib --profile
    # capi-release) and the C firmware (arm-none-eabi-gcc), runs it, compares.
    cargo test -p bas-e2e --test it --locked firmware_parity::c_firmware_matches_host_bit_for_bit -- --nocapture
fi

section "done"
echo "capi CI passed"
