#!/usr/bin/env bash
# Creates scripts/.venv with the pinned evaluation packages (requirements-eval.txt).
# Idempotent: an existing venv is reused and only re-synced when the pins are not met.
# Usage: bash scripts/setup-eval.sh   (PYTHON=python3.11 to choose the interpreter)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
req="$here/requirements-eval.txt"
py="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import sys' >/dev/null 2>&1; then
    rm -rf "$venv"
    "$py" -m venv "$venv"
fi

# Compare the pinned lines against what is installed; install only on a mismatch.
want="$(grep -Ev '^\s*(#|$)' "$req" | tr 'A-Z' 'a-z' | sort)"
have="$("$venv/bin/python" -m pip freeze 2>/dev/null | tr 'A-Z' 'a-z' | sort)"
missing="$(comm -23 <(printf '%s\n' "$want") <(printf '%s\n' "$have"))"
if [ -n "$missing" ]; then
    "$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$req"
fi
"$venv/bin/python" - <<'PY'
import cv2, numpy, PIL
print(f"eval venv ok: opencv {cv2.__version__}, numpy {numpy.__version__}, pillow {PIL.__version__}")
PY
