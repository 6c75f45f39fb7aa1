#!/usr/bin/env bash
# Build the gradeflow Python package (an abi3 wheel, with maturin) and install it, with
# numpy, the test tools and onnxruntime, into the virtual environment VENV (default: .venv at
# the repository root), created if absent. onnxruntime is the learned nodes' optional backend:
# the tests load its shared library from the wheel (docs/models.md, "Backends"); 1.31 is the
# API the workspace's ort crate (2.0.0-rc.15) is written against. Python nodes then run with `python = ".venv/bin/python"`
# or GRADEFLOW_PYTHON=.venv/bin/python.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
venv="${1:-$root/.venv}"
python="${PYTHON:-python3}"
[[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "maturin>=1.9,<2" "numpy>=1.24" "pytest>=8" "onnxruntime==1.31.1"
# The workspace's target directory: the package shares its build of gradeflow-core.
export CARGO_TARGET_DIR="$root/target"
rm -rf "$root/target/wheels"
"$venv/bin/maturin" build --release --quiet --manifest-path "$root/core/python/Cargo.toml" \
    --interpreter "$venv/bin/python" --out "$root/target/wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall \
    --no-deps "$root"/target/wheels/gradeflow-*.whl
echo "gradeflow $("$venv/bin/python" -c 'import gradeflow, sys; print(gradeflow.__file__)')"
