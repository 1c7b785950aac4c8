#!/usr/bin/env bash
# Creates train/.venv and installs the pinned requirements. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
if ! .venv/bin/pip freeze 2>/dev/null | sort | comm -13 - <(grep -vE '^\s*(#|$)' requirements.txt | sort) | grep -q .; then
    echo "train/.venv: requirements already satisfied"
else
    .venv/bin/pip install --upgrade pip >/dev/null
    .venv/bin/pip install -r requirements.txt
fi
