#!/usr/bin/env bash
# The suite under load (issue 30, item 4): the default test run with two CPU
# burners per core running beside it, as on a shared machine at a load of ~3x
# the core count.  The burners are plain busy loops at normal priority; they
# are bounded (killed after --max, default 3600 s) and killed when this script
# ends, however it ends (exit, Ctrl-C, SIGTERM).
#
#   tools/load_test.sh                     # the README's test command, loaded
#   tools/load_test.sh -m "slow or not slow"   # extra pytest arguments: the full pass
#   BURNERS_PER_CORE=3 tools/load_test.sh  # heavier
#   LOAD_TEST_MAX=7200 tools/load_test.sh  # a longer bound for the burners [s]
#
# Exit code: pytest's.  Prints the load average before and after.
set -uo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
per_core=${BURNERS_PER_CORE:-2}
max=${LOAD_TEST_MAX:-3600}
cores=$("$PY" -c 'import os; print(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())')
n=$((cores * per_core))

pids=()
cleanup() {
    for p in "${pids[@]}"; do
        kill "$p" 2>/dev/null
    done
    wait "${pids[@]}" 2>/dev/null
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

for _ in $(seq "$n"); do
    # a busy loop that ends by itself after $max s even if this script is SIGKILLed
    timeout "$max" "$PY" -c 'while True: pass' &
    pids+=("$!")
done
echo "load_test: $n burners ($per_core per core on $cores cores), bounded to $max s" >&2
echo "load_test: load average before: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null)" >&2

start=$(date +%s)
"$PY" -m pytest -q "$@"
rc=$?
echo "load_test: pytest exit $rc after $(( $(date +%s) - start )) s; load average: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null)" >&2
exit "$rc"
