#!/usr/bin/env bash
# The project's test command (the README's second command runs this after installing).
# Tests run on every core (pytest-xdist, from the dev extra); TDG_TEST_WORKERS=N picks N,
# TDG_TEST_WORKERS=0 runs them in one process. Modules that build module-scoped fixtures, and
# the two browser tests, are each kept on one worker (their `xdist_group` mark, --dist loadgroup).
set -euo pipefail
cd "$(dirname "$0")/.."
ruff check tacdexgrasp app tests tools examples
workers="${TDG_TEST_WORKERS:-auto}"
if [[ "$workers" == 0 ]]; then
    exec python3 -m pytest tests
fi
if ! python3 -c "import xdist" 2>/dev/null; then
    echo "scripts/test.sh: pytest-xdist is missing; install the dev extra" \
         "(python3 -m pip install -e \".[dev]\") or run with TDG_TEST_WORKERS=0" >&2
    exit 2
fi
exec python3 -m pytest -n "$workers" --dist loadgroup tests
