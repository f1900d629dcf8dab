#!/usr/bin/env bash
# Run every package's tests (colcon test) and the cross-package system tests in test/, then
# print one closing line `N passed, N failed` over all of them. Exits non-zero on any failure.
# Expects the workspace environment (scripts/env.sh) and a built workspace (./achord setup).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# Results of earlier runs must not be counted again.
find build -maxdepth 3 \( -name pytest.xml -o -name test_results \) -prune -exec rm -rf {} + \
  2>/dev/null
mkdir -p build/achord_system_tests

echo "[achord test] package tests (colcon test)"
colcon test --executor sequential --event-handlers console_cohesion+ summary+ \
  --pytest-args -p no:cacheprovider "$@"
colcon_rc=$?

echo "[achord test] system tests (test/)"
python -m pytest -p no:cacheprovider -q test \
  --junitxml=build/achord_system_tests/pytest.xml "$@"
system_rc=$?
[ "$system_rc" -eq 5 ] && system_rc=0  # no system test collected is not a failure by itself

python scripts/test_summary.py build
summary_rc=$?
if [ $colcon_rc -ne 0 ] || [ $system_rc -ne 0 ] || [ $summary_rc -ne 0 ]; then
  colcon test-result --test-result-base build --verbose >/dev/null 2>&1 || true
  exit 1
fi
