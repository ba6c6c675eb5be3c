#!/usr/bin/env bash
# The project's test command (the README's second command runs this after installing).
set -euo pipefail
cd "$(dirname "$0")/.."
ruff check tacdexgrasp app tests tools examples
python3 -m pytest tests
