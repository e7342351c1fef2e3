#!/usr/bin/env bash
# Fuzzing bas-runtime (nightly + cargo-fuzz; not part of `cargo test`).
#
#   tools/fuzz-corpus.sh replay          replay the committed corpora (fast; what CI can run)
#   tools/fuzz-corpus.sh seed            (re)write the seed blobs of every controller and
#                                        basis kind into fuzz/corpus/load_and_decide/
#   tools/fuzz-corpus.sh run [SECONDS]   seed, fuzz both targets (default 600 s in all,
#                                        two thirds load_and_decide), then minimise the
#                                        corpora with `cargo fuzz cmin`
#
# Needs: `rustup toolchain install nightly` and `cargo install cargo-fuzz`.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cmd="${1:-replay}"

need_fuzz() {
    command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
}

seed() {
    (cd "$root" && BAS_WRITE_CORPUS="$root/fuzz/corpus/load_and_decide" \
        cargo test -p bas-runtime --features testkit --test it mutation::write_fuzz_corpus -- --quiet)
}

replay() {
    need_fuzz
    cd "$root/fuzz"
    local log
    log="$(mktemp)"
    for t in load_and_decide spec_roundtrip; do
        mkdir -p "corpus/$t"
        if ! cargo +nightly fuzz run "$t" "corpus/$t" -- -runs=0 >"$log" 2>&1; then
            cat "$log"
            echo "fuzz replay: FAIL: $t crashed on its corpus"
            exit 1
        fi
        echo "fuzz replay: $t: $(grep -E '^Done' "$log")"
    done
    rm -f "$log"
    echo "fuzz replay: OK"
}

run() {
    local total="${1:-600}"
    need_fuzz
    seed
    cd "$root/fuzz"
    local a=$((total * 2 / 3)) b=$((total - total * 2 / 3))
    mkdir -p corpus/load_and_decide corpus/spec_roundtrip
    cargo +nightly fuzz run load_and_decide corpus/load_and_decide -- \
        -max_total_time="$a" -timeout=10 -rss_limit_mb=1024 -max_len=8192 -print_final_stats=1
    cargo +nightly fuzz run spec_roundtrip corpus/spec_roundtrip -- \
        -max_total_time="$b" -timeout=10 -rss_limit_mb=1024 -print_final_stats=1
    cargo +nightly fuzz cmin load_and_decide corpus/load_and_decide
    cargo +nightly fuzz cmin spec_roundtrip corpus/spec_roundtrip
    for t in load_and_decide spec_roundtrip; do
        echo "$t: $(ls "corpus/$t" | wc -l) inputs, $(du -sh --apparent-size "corpus/$t" | cut -f1)"
    done
}

case "$cmd" in
replay) replay ;;
seed) seed ;;
run) run "${2:-600}" ;;
*) sed -n '2,12p' "$0"; exit 2 ;;
esac
