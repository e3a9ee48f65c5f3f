#!/usr/bin/env bash
# The whole test suite (and the style check), after bootstrapping the venv.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
cd "$root"
"$venv/bin/python" -m flake8 amb_ros test setup.py launch
"$venv/bin/ament_pep257" amb_ros test setup.py launch > /dev/null || "$venv/bin/ament_pep257" amb_ros test setup.py launch
exec "$venv/bin/python" -m pytest -q "$@"
