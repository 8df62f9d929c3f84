#!/usr/bin/env bash
# iKinQP beside mink on the same contact-rich scenes (scripts/bench_vs_mink.py), in one run.
# Sets up .venv-mink (mink and its DAQP solver need numpy 2; robosuite in .venv pins numpy 1 and
# an old mink), builds the ikinqp module in release into it, exports the reach task's MuJoCo
# scene with .venv, and runs the bench. Results: results/bench-vs-mink (OUT=... elsewhere).
#   REPEATS  timed corrections per scene and side (default 5)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-results/bench-vs-mink}"
[[ -x .venv/bin/python ]] || bash scripts/setup.sh
if ! command -v uv >/dev/null 2>&1; then export PATH="$HOME/.local/bin:$PATH"; fi
mujoco="$(.venv/bin/python -c 'import mujoco; print(mujoco.__version__)')"
if [[ ! -x .venv-mink/bin/python ]]; then
  uv venv --quiet --python 3.11 .venv-mink
fi
echo "bench_vs_mink: mink 1.1.0, daqp 0.11.0, mujoco $mujoco into .venv-mink"
VIRTUAL_ENV="$PWD/.venv-mink" uv pip install --quiet "mink==1.1.0" "daqp==0.11.0" "mujoco==$mujoco"
echo "bench_vs_mink: building the ikinqp module (release)"
wheels="${CARGO_TARGET_DIR:-target}/wheels-release"
.venv/bin/maturin build --quiet --release -m services/pyikinqp/Cargo.toml -o "$wheels"
VIRTUAL_ENV="$PWD/.venv-mink" uv pip install --quiet --no-deps --reinstall "$wheels"/ikinqp-*.whl
scene="$(mktemp -d)"
trap 'rm -rf "$scene"' EXIT
.venv/bin/python scripts/bench_vs_mink.py export "$scene"
.venv-mink/bin/python scripts/bench_vs_mink.py bench "$scene" --out "$out" --repeats "${REPEATS:-5}"
