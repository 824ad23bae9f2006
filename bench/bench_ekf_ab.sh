#!/bin/sh
# ekf.c of a git revision (default main) beside this tree's, in one C process: bits and speed.
#     sh bench/bench_ekf_ab.sh [REV] [TRIALS]
# Same flags as planquad.sim.native._build (-O2 -ffp-contract=off); bench/ekf_ab_harness.c.
set -e
root=$(cd "$(dirname "$0")/.." && pwd)
rev=${1:-main}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
git -C "$root" show "$rev:planquad/sim/native/ekf.c" | sed \
  -e 's/^void planquad_ekf_predict(/void old_predict(/' -e 's/^int planquad_ekf_update(/int old_update(/' \
  -e 's/planquad_ekf_\(solve\|nees\|predict_batch\|update_batch\|nees_batch\)(/old_\1(/g' \
  -e 's/planquad_ekf_predict(f + i/old_predict(f + i/; s/planquad_ekf_update(f + i/old_update(f + i/' > "$work/old.c"
git -C "$root" show "$rev:planquad/sim/native/ekf.h" > "$work/ekf.h"
cd "$work"
gcc -O2 -ffp-contract=off -I. -c old.c -o old.o
gcc -O2 -ffp-contract=off -I"$root/planquad/sim/native" -c "$root/planquad/sim/native/ekf.c" -o new.o
gcc -O2 -ffp-contract=off -I"$root/planquad/sim/native" "$root/bench/ekf_ab_harness.c" old.o new.o -lm -o harness
./harness "${2:-200000}"
