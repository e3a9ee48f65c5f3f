#!/usr/bin/env bash
# Run a short lockstep amb run N times while two busy processes load both cores; print how
# many bags were complete (amb run exits 1 and names each topic it lacks otherwise).
# Usage: scripts/lockstep_loss.sh N [amb run options, e.g. --compose]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
runs=${1:?usage: lockstep_loss.sh N [amb run options]}
shift
out=$(mktemp -d /tmp/amb_loss_XXXX)
cd "$root"
. "$root/scripts/busy_load.sh"
complete=0
for run in $(seq 1 "$runs"); do
  code=0
  "$venv/bin/amb" run beam_pid --timing lockstep --duration 0.03 --no-plot --json \
    -p flux_estimator.method:=blended --bag "$out/bag$run" "$@" \
    > "$out/run$run.json" 2> "$out/run$run.err" || code=$?
  if [ "$code" -eq 0 ]; then
    complete=$((complete + 1))
    echo "run $run: complete"
  else
    echo "run $run: exit $code: $(tail -n 1 "$out/run$run.err")"
  fi
done
echo "$complete of $runs bags complete; logs: $out"
