#!/usr/bin/env bash
# The whole test suite (and the style check), after bootstrapping the venv.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/bootstrap.sh")
cd "$root"
"$venv/bin/python" -m flake8 amb_ros test setup.py launch
"$venv/bin/ament_pep257" amb_ros test setup.py launch > /dev/null || "$venv/bin/ament_pep257" amb_ros test setup.py launch
# the kernels compiled (or loaded) once, before two workers share the cache
"$venv/bin/python" -c 'from amb_ros.core.warmup import compile_kernels; compile_kernels()'
# two workers: each runs half of the network tests in order (two groups), the rest spread
exec "$venv/bin/python" -m pytest -q -n 2 --dist loadgroup --durations=25 "$@"
