#!/usr/bin/env bash
# Where the firmware's instructions go: runs the release firmware (already built, e.g. by
# tools/qemu/bench.sh or run-parity.sh) under the counting plugin with `prof=`, then sums
# the executions per function symbol (whole run, all blobs).
#   tools/qemu/profile.sh [top-N]          # table of the top functions
#   PROF_ANNOTATE=<symbol-substring> tools/qemu/profile.sh   # also per-instruction counts
#   PROF_MARKED=1 tools/qemu/profile.sh    # only inside the measured decisions
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
ELF="$ROOT/firmware/target/thumbv7em-none-eabihf/release/bas-firmware"
SO="$ROOT/firmware/target/insn_count.so"
[ -f "$SO" ] || cc -shared -fPIC -O2 -o "$SO" "$ROOT/tools/qemu/insn_count.c"
OUT=$(mktemp -d)
MARK=$(llvm-nm "$ELF" | awk '$3=="bas_mark"{print $1}')
timeout 300 qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -kernel "$ELF" \
    -plugin "$SO,addr=0x$MARK,out=$OUT/counts.txt,prof=$OUT/prof.txt${PROF_MARKED:+,marked=1}" >/dev/null
llvm-nm --print-size --size-sort -C "$ELF" | awk 'NF>=4 && ($3=="T"||$3=="t"){print}' >"$OUT/syms.txt"
ELF_PATH="$ELF" python3 - "$OUT" "${1:-25}" <<'PY'
import sys, bisect, os, subprocess
out, top = sys.argv[1], int(sys.argv[2])
syms = []
for l in open(f"{out}/syms.txt"):
    a, s, _, *name = l.split()
    syms.append((int(a, 16) & ~1, int(s, 16), " ".join(name)))
syms.sort()
starts = [s[0] for s in syms]
per, total, perpc = {}, 0, {}
for l in open(f"{out}/prof.txt"):
    a, c = l.split(); a = int(a, 16); c = int(c)
    total += c; perpc[a] = c
    i = bisect.bisect_right(starts, a) - 1
    name = syms[i][2] if i >= 0 and a < syms[i][0] + syms[i][1] else "?"
    per[name] = per.get(name, 0) + c
for n, c in sorted(per.items(), key=lambda x: -x[1])[:top]:
    print(f"{c:>12} {100*c/total:5.1f}%  {n[:110]}")
ann = os.environ.get("PROF_ANNOTATE")
if ann:
    elf = os.environ.get("ELF") or ""
    for a, s, n in syms:
        if ann in n:
            dis = subprocess.run(["llvm-objdump", "-d", "--no-show-raw-insn", f"--start-address={a}",
                                  f"--stop-address={a+s}", sys.argv[0] if False else os.environ["ELF_PATH"]],
                                 capture_output=True, text=True).stdout
            for line in dis.splitlines():
                try: pc = int(line.split(":")[0], 16)
                except ValueError: print(line); continue
                print(f"{perpc.get(pc, 0):>10} {line}")
PY
rm -rf "$OUT"
