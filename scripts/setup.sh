#!/usr/bin/env bash
# All set-up for a fresh machine: .venv, torch (CPU build unless a GPU is present), the project.
# Idempotent and quick when nothing changed: the project install is skipped while pyproject.toml
# matches the stamp written after the last successful install.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}
TORCH_VERSION=2.13.0

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV"
    "$PYTHON" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
fi
PIP=("$VENV/bin/python" -m pip)

if ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
    if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
        echo "setup: GPU found, installing torch==$TORCH_VERSION (CUDA build)"
        "${PIP[@]}" install --quiet "torch==$TORCH_VERSION"
    else
        # The local-version pin matches only CPU wheels, so a CUDA build can never be pulled by accident.
        echo "setup: no GPU, installing torch==$TORCH_VERSION+cpu"
        "${PIP[@]}" install --quiet "torch==$TORCH_VERSION+cpu" || {
            echo "setup: torch==$TORCH_VERSION+cpu not found. Point pip at a CPU wheel, e.g." >&2
            echo "       PIP_FIND_LINKS=/dir/with/wheels or PIP_EXTRA_INDEX_URL=<PyTorch CPU index>." >&2
            exit 1
        }
    fi
fi

stamp="$VENV/.cac-explain-installed"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing cac-explain and its dependencies"
    "${PIP[@]}" install --quiet -e ".[dev,all]"
    echo "$want" > "$stamp"
fi

# The dashboard's JavaScript linter (eslint, pinned in package-lock.json), when npm is there.
if command -v npm >/dev/null 2>&1; then
    node_stamp="node_modules/.cac-explain-installed"
    want_node=$(sha256sum package-lock.json | cut -d' ' -f1)
    if [ ! -f "$node_stamp" ] || [ "$(cat "$node_stamp")" != "$want_node" ]; then
        echo "setup: installing the JavaScript linter (npm ci)"
        npm ci --no-audit --no-fund --silent
        echo "$want_node" > "$node_stamp"
    fi
else
    echo "setup: npm not found; the JavaScript lint is skipped"
fi
