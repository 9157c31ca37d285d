#!/usr/bin/env bash
# Mutation testing of the core modules with mutmut, one module at a time, one mutant at a time
# (not part of CI; docs/testing.md). Needs the mutation extra:  .venv/bin/pip install -e '.[dev,mutation]'
#   scripts/mutation.sh [--json FILE] [operators|ga|fitness|qdsega|task|checkpoint ...]
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
exec "$PY" scripts/mutation.py "$@"
