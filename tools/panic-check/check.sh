#!/usr/bin/env bash
# Link-time proof that bas-runtime's load and decide paths cannot panic on the target.
#
#   tools/panic-check/check.sh             build for thumbv7em-none-eabihf with the firmware
#                                          profile; PASS if it links, FAIL if a panic path
#                                          survives (the panic handler's symbol is undefined)
#   tools/panic-check/check.sh --strict    the same with overflow checks on (stricter than
#                                          any release firmware; informational)
#   tools/panic-check/check.sh --diagnose  link with a real panic handler and list every
#                                          instruction that calls into the panic machinery,
#                                          with its source line
#   tools/panic-check/check.sh --diagnose --strict   the same, with overflow checks on
#   tools/panic-check/check.sh --selftest  prove the check can fail: insert a deliberate
#                                          out-of-bounds index into a copy of this crate and
#                                          expect the link to fail
#
# Exit status: 0 on PASS (for --selftest: the deliberate panic was detected), 1 on FAIL.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
mode="${1:-}"
target=thumbv7em-none-eabihf
export CARGO_TARGET_DIR="${PANIC_CHECK_TARGET_DIR:-$root/target/panic-check}"

if ! rustup target list --installed 2>/dev/null | grep -qx "$target"; then
    rustup target add "$target"
fi

build() { # dir, extra cargo args...
    local dir="$1"
    shift
    (cd "$dir" && cargo build --release --locked "$@" 2>&1) || return 1
}

case "$mode" in
"" | --strict)
    profile=(--release)
    [ "$mode" = --strict ] && profile=(--profile strict)
    log="$(mktemp)"
    if (cd "$here" && cargo build "${profile[@]}" 2>&1) >"$log"; then
        echo "panic-check: PASS: Policy::new_checked + Controller::decide (all controller kinds) link for $target with no panic path${mode:+ ($mode)}"
        rm -f "$log"
        exit 0
    fi
    if grep -q "undefined symbol: bas_runtime_panic_path_linked" "$log"; then
        grep -E "undefined symbol|referenced by|>>>" "$log" | sed 's/^/  /' | head -20
        echo "panic-check: FAIL: a panic path survives in bas-runtime's load/decide code${mode:+ ($mode)}; run $0 --diagnose to see where"
    else
        cat "$log"
        echo "panic-check: FAIL: the build failed for another reason (see above)"
    fi
    rm -f "$log"
    exit 1
    ;;
--diagnose)
    # `--diagnose --strict`: the same with overflow checks on.
    export CARGO_TARGET_DIR="$CARGO_TARGET_DIR-diagnose${2:+-strict}"
    [ "${2:-}" = --strict ] && export CARGO_PROFILE_RELEASE_OVERFLOW_CHECKS=true
    (cd "$here" && CARGO_PROFILE_RELEASE_DEBUG=line-tables-only CARGO_PROFILE_RELEASE_STRIP=false \
        cargo build --release --features diagnose)
    objdump="$(command -v llvm-objdump || ls /usr/bin/llvm-objdump-* 2>/dev/null | head -1 || true)"
    [ -n "$objdump" ] || { echo "panic-check: --diagnose needs llvm-objdump (apt-get install llvm)"; exit 1; }
    "$objdump" -d -l --demangle --no-show-raw-insn "$CARGO_TARGET_DIR/$target/release/panic-check" |
        python3 -c '
import re, sys
src, func, hits = "", "", 0
for line in sys.stdin:
    line = line.rstrip()
    m = re.match(r"^[0-9a-f]+ <([^$].*)>:$", line)
    if m: func = m.group(1); continue
    if line.startswith("; /") or line.startswith("; ."): src = line[2:]; continue
    if re.search(r"\bb(l|\.w|eq\.w|ne\.w)?\s.*<(core::panicking|core::slice::index::.*fail|core::option::.*failed|core::result::unwrap_failed)", line) \
       and not func.startswith(("core::panicking", "__rustc")):
        hits += 1
        print(f"panic call in {func}\n    {line.strip()}\n    source: {src}")
print(f"{hits} panic call site(s) outside the panic machinery")
sys.exit(1 if hits else 0)
'
    ;;
--selftest)
    # 1. The trivial body (no runtime calls) must link: the harness itself is sound.
    # 2. The same body with `[1u8][black_box(5)]` inserted must fail to link.
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"' EXIT
    cp -r "$here/." "$tmp/"
    rm -rf "$tmp/target"
    sed -i "s|path = \"../../bas-runtime\"|path = \"$root/bas-runtime\"|" "$tmp/Cargo.toml"
    if ! (cd "$tmp" && cargo build --release --features selftest) >"$tmp/base.log" 2>&1; then
        cat "$tmp/base.log"
        echo "panic-check: selftest FAIL: the panic-free baseline does not link"
        exit 1
    fi
    sed -i 's|// PANIC-CHECK-SELFTEST.*|black_box([1u8][black_box(5usize)]);|' "$tmp/src/main.rs"
    grep -q 'black_box(\[1u8\]\[black_box(5usize)\])' "$tmp/src/main.rs"
    (cd "$tmp" && cargo build --release --features selftest) >"$tmp/bad.log" 2>&1 || true
    if grep -q "undefined symbol: bas_runtime_panic_path_linked" "$tmp/bad.log"; then
        echo "panic-check: selftest PASS: the baseline links, and a deliberate out-of-bounds index makes the link fail"
        exit 0
    fi
    cat "$tmp/bad.log"
    echo "panic-check: selftest FAIL: a deliberate panic path linked; the check proves nothing"
    exit 1
    ;;
*)
    sed -n '2,17p' "$0"
    exit 2
    ;;
esac
