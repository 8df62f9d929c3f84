#!/usr/bin/env bash
# Idempotent setup on a fresh machine: Python venv (.venv) with the simulation package and its
# extras, a second venv (.venv-viz) for the rerun bridge, a debug build of the Rust workspace,
# and the corrector's Python module `ikinqp` (services/pyikinqp, built with maturin) in .venv.
# Everything comes from PyPI and crates.io.
#   IKQ_EXTRAS   pip extras of ikq-sim to install (default: train,test,dev)
#   IKQ_VIZ      1 (default): also set up .venv-viz; 0: skip it
#   IKQ_PROFILE  cargo profile for the binaries: debug (default) or release
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${IKQ_EXTRAS:-train,test,dev}"
profile="${IKQ_PROFILE:-debug}"

if ! command -v uv >/dev/null 2>&1; then
  python3 -m pip install --quiet --user uv 2>/dev/null || python3 -m pip install --quiet uv
  export PATH="$HOME/.local/bin:$PATH"
fi
if [[ ! -x .venv/bin/python ]]; then
  uv venv --quiet --python 3.11 .venv
fi
stamp=".venv/.ikq-installed-${extras//,/-}"
if [[ ! -f "$stamp" || python-sim/pyproject.toml -nt "$stamp" ]]; then
  echo "setup: installing python-sim[$extras] into .venv"
  VIRTUAL_ENV="$PWD/.venv" uv pip install --quiet -e "python-sim[$extras]"
  touch "$stamp"
fi

# The rerun bridge lives in its own venv: rerun-sdk needs numpy >= 2, robosuite (through mink)
# numpy < 2. It runs ikq_sim's bridge, key and message modules, none of which import robosuite.
if [[ "${IKQ_VIZ:-1}" == "1" ]]; then
  if [[ ! -x .venv-viz/bin/python ]]; then
    uv venv --quiet --python 3.11 .venv-viz
  fi
  vstamp=".venv-viz/.ikq-installed"
  if [[ ! -f "$vstamp" || python-sim/viz-requirements.txt -nt "$vstamp" ]]; then
    echo "setup: installing the rerun bridge into .venv-viz"
    pb="$(.venv/bin/python -c 'import google.protobuf as p; print(p.__version__)')"
    VIRTUAL_ENV="$PWD/.venv-viz" uv pip install --quiet -r python-sim/viz-requirements.txt \
      "protobuf==$pb"
    VIRTUAL_ENV="$PWD/.venv-viz" uv pip install --quiet --no-deps -e python-sim
    touch "$vstamp"
  fi
fi

echo "setup: generating the Python ikq.v1 messages from proto/"
.venv/bin/python -c "from ikq_sim.proto.generate import main; main()" > /dev/null

echo "setup: building the Rust workspace ($profile)"
if [[ "$profile" == "release" ]]; then
  cargo build --quiet --release --workspace
else
  cargo build --quiet --workspace
fi

echo "setup: building the Python module ikinqp into .venv ($profile)"
if [[ ! -x .venv/bin/maturin ]]; then
  VIRTUAL_ENV="$PWD/.venv" uv pip install --quiet "maturin>=1.7,<2"
fi
maturin_flags=()
if [[ "$profile" == "release" ]]; then maturin_flags+=(--release); fi
rm -rf target/wheels/ikinqp
.venv/bin/maturin build --quiet "${maturin_flags[@]}" -m services/pyikinqp/Cargo.toml \
  -o target/wheels/ikinqp > /dev/null
# --no-deps: numpy is already there, at the version robosuite needs
VIRTUAL_ENV="$PWD/.venv" uv pip install --quiet --no-deps --reinstall target/wheels/ikinqp/*.whl
