#!/usr/bin/env bash
# The main job: bootstrap the venv, then run the default scenario end to end (bag + report).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
exec "$venv/bin/amb" "${AMB_MAIN:-sim}" "$@"
