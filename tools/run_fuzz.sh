#!/usr/bin/env bash
# `make fuzz`: the fuzz suites (pytest -m fuzz) in full: POULBOT_FUZZ_EXAMPLES generated inputs per test
# (10000 unless set), with random seeds; `make test` runs the same tests with 200 inputs and a fixed seed.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
. ./env.sh
export POULBOT_FUZZ_EXAMPLES="${POULBOT_FUZZ_EXAMPLES:-10000}"
echo "fuzz: ${POULBOT_FUZZ_EXAMPLES} generated inputs per test"
# A test of 10000 examples may take many minutes on a loaded machine: no per-test timeout unless a test sets one.
exec python -m pytest -m fuzz -p no:cacheprovider --timeout=0 --hypothesis-show-statistics "$@"
