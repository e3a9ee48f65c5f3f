#!/usr/bin/env bash
# Run the network tests N times in a row while two busy processes load both cores; print the
# failures per test. Usage: scripts/stress_tests.sh N [pytest arguments, e.g. -k restart]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
rounds=${1:?usage: stress_tests.sh N [pytest arguments]}
shift
out=$(mktemp -d /tmp/amb_stress_XXXX)
cd "$root"
. "$root/scripts/busy_load.sh"
for round in $(seq 1 "$rounds"); do
  start=$(date +%s)
  "$venv/bin/python" -m pytest -q -m network -p no:cacheprovider \
    --junitxml="$out/round$round.xml" "$@" > "$out/round$round.log" 2>&1 || true
  echo "round $round: $(tail -n 1 "$out/round$round.log") ($(( $(date +%s) - start )) s)"
done
kill "${busy[@]}" 2> /dev/null || true
"$venv/bin/python" "$root/scripts/stress_summary.py" "$out"/round*.xml
echo "logs: $out"
