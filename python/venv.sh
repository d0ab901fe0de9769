#!/usr/bin/env bash
# Creates (or refreshes) a virtual environment with the flowrt Python package (editable) and its
# dependencies from PyPI (iceoryx2 0.10.0, numpy; no torch). Usage: python/venv.sh VENV_DIR
set -euo pipefail
venv="${1:?usage: python/venv.sh VENV_DIR (e.g. target/py-venv)}"
here="$(cd "$(dirname "$0")" && pwd)"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check -e "$here"
"$venv/bin/python" -c "import flowrt, iceoryx2, numpy"
