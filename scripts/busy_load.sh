# Sourced by the load checks (stress_tests.sh, lockstep_loss.sh): with $venv set, compile the
# kernels, then load both cores with two busy processes until the calling script exits.
"$venv/bin/python" -c 'from amb_ros.core.warmup import compile_kernels; compile_kernels()'
busy=()
for _ in 1 2; do
  "$venv/bin/python" -c 'while True: pass' &
  busy+=($!)
done
trap 'kill "${busy[@]}" 2> /dev/null || true' EXIT
