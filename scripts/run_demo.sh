#!/usr/bin/env bash
# The main job: bootstrap the venv, then run a scenario end to end as a node network
# (bag + metrics + plot report). Default: baloh_beam_product_sine for 0.5 s of rig time.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
cd "$root"
if [ $# -eq 0 ]; then
  set -- baloh_beam_product_sine --duration 0.5
fi
exec "$venv/bin/amb" run "$@"
