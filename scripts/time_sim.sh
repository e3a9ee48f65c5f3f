#!/usr/bin/env bash
# Time `amb sim` as a user does, with /usr/bin/time: per scenario two 0.05 s runs and one
# 6.05 s run (interleaved: 0.05, 6.05, 0.05), without the bag and with the bag and the report.
# The end-to-end real-time factor is 6 s / (wall(6.05 s) - best wall(0.05 s)); on a shared
# machine the same from CPU time (user + system) is printed beside it, as it varies less.
# Usage: scripts/time_sim.sh [scenario ...]   (AMB=<command> times another amb, e.g. a
# checkout of main: AMB="env PYTHONPATH=/path/to/main .venv/bin/python -m amb_ros.tools.cli")
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
amb=${AMB:-$root/.venv/bin/amb}
scenarios=("$@")
[ ${#scenarios[@]} -gt 0 ] || scenarios=(baloh_beam_product_sine tsiotras_zero_bias_clf
                                         queiroz_disk_backstepping)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"  # not the source tree: python -m would import the amb_ros of the working folder
# "wall cpu" of one command [s]
times() { /usr/bin/time -f '%e %U %S' "$@" 2>&1 >/dev/null | tail -1 | awk '{print $1, $2 + $3}'; }
printf '%-28s %-7s %15s %15s %15s %7s %7s\n' scenario mode '0.05 s wall/cpu' \
  '0.05 s wall/cpu' '6.05 s wall/cpu' 'factor' 'cpu f.'
for name in "${scenarios[@]}"; do
  for mode in no-bag bag; do
    opt() { if [ "$mode" = no-bag ]; then echo --no-bag; else echo --bag "$tmp/$name-$1"; fi; }
    read -r wa ca <<< "$(times $amb sim "$name" --duration 0.05 $(opt a))"
    read -r wc cc <<< "$(times $amb sim "$name" --duration 6.05 $(opt c))"
    read -r wb cb <<< "$(times $amb sim "$name" --duration 0.05 $(opt b))"
    python3 - "$name" "$mode" "$wa" "$ca" "$wb" "$cb" "$wc" "$cc" <<'PY'
import sys
name, mode, *v = sys.argv[1:]
wa, ca, wb, cb, wc, cc = map(float, v)
f = 6.0 / max(wc - min(wa, wb), 1e-3)
g = 6.0 / max(cc - min(ca, cb), 1e-3)
print(f'{name:28s} {mode:7s} {wa:7.2f}/{ca:<7.2f} {wb:7.2f}/{cb:<7.2f} {wc:7.2f}/{cc:<7.2f} '
      f'{f:7.1f} {g:7.1f}')
PY
  done
done
