#!/usr/bin/env bash
# The test suite's own checks (docs/development.md, "Running the tests"): it passes in random order for three seeds
# (pytest-randomly, seeded: modules, then the tests within each, shuffled) and while two CPU-burning
# processes load the machine. Run from an installed checkout (the README's test command made .venv).
#   scripts/check_suite.sh            # seeds 1 2 3, then the busy run
#   SEEDS="7" BUSY=0 scripts/check_suite.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
for seed in ${SEEDS-1 2 3}; do
    echo "== random order, seed $seed"
    "$py" -m pytest -q -n 2 -p randomly --randomly-seed="$seed"
done
if [ "${BUSY:-1}" != 0 ]; then
    echo "== two CPU-burning processes in the background"
    burners=()
    for _ in 1 2; do
        bash -c 'while :; do :; done' &
        burners+=($!)
    done
    trap 'kill "${burners[@]}" 2>/dev/null || true' EXIT
    "$py" -m pytest -q -n 2
fi
