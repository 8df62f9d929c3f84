#!/usr/bin/env bash
# Build the ikq container images on a Docker engine that has no registry: nothing is pulled.
#
#   ikq-base:bookworm      a minimal Debian root file system made with debootstrap (Debian's
#                          packages are reachable) and `docker import`ed; python3 included
#   ikq-services:<tag>     ikq-registry, ikq-corrector, ikq-orchestrator, ikq-alive and zenohd
#                          (built from crates.io with `cargo install zenohd@<the services' zenoh>`)
#   ikq-worker:<tag>       robosuite + mujoco + eclipse-zenoh + the shipped policy (no torch)
#                          + the corrector's Python module (ikinqp, built here with maturin)
#   ikq-rerun:<tag>        the rerun bridge
#
# <tag> is the git revision (`git rev-parse --short HEAD`, "-dirty" with uncommitted changes),
# and each image is also tagged `latest`, which deploy/compose.yaml uses unless IKQ_TAG says
# otherwise; with IKQ_TAG set, only that tag. Rebuilding is incremental: the base is made once, Rust builds are cargo's, and
# each image's dependency layer is reused until its requirements change.
#   IKQ_TAG        override the tag
#   IKQ_MIRROR     Debian mirror for debootstrap (default http://deb.debian.org/debian)
#   IKQ_ZENOHD     a zenohd binary to use instead of building one (its version must match)
#   IKQ_IMAGE_PROFILE  cargo profile of the service binaries: release (default) or debug
#                  (the CI test uses debug: the same code, without a second cold build)
set -euo pipefail
cd "$(dirname "$0")/../.."
export PATH="$HOME/.cargo/bin:$HOME/.local/bin:$PATH"
rev="$(git rev-parse --short HEAD)"
git diff --quiet HEAD -- 2>/dev/null || rev="$rev-dirty"
tag="${IKQ_TAG:-$rev}"
base="ikq-base:bookworm"
target="${CARGO_TARGET_DIR:-$PWD/target}"

need() { command -v "$1" >/dev/null 2>&1 || { echo "build.sh: $1 is missing ($2)" >&2; exit 2; }; }
need docker "a Docker engine"
need debootstrap "apt-get install debootstrap"
need cargo "the Rust toolchain"

# 1. The base image, once.
if ! docker image inspect "$base" >/dev/null 2>&1; then
  root="$(mktemp -d /var/tmp/ikq-rootfs.XXXXXX)"
  trap 'rm -rf "$root"' EXIT
  echo "build.sh: debootstrap bookworm into $root"
  debootstrap --variant=minbase --include=ca-certificates,python3,python3-venv \
    bookworm "$root" "${IKQ_MIRROR:-http://deb.debian.org/debian}" > "$root.log" 2>&1 \
    || { tail -20 "$root.log" >&2; exit 1; }
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
  tar -C "$root" -c . | docker import -c 'CMD ["/bin/bash"]' - "$base" > /dev/null
  rm -f "$root.log"
  echo "build.sh: imported $base"
fi

# 2. Binaries: the workspace and zenohd at the same zenoh version.
profile="${IKQ_IMAGE_PROFILE:-release}"
echo "build.sh: cargo build ($profile, workspace)"
case "$profile" in
  release) cargo build --quiet --release --workspace ;;
  debug) cargo build --quiet --workspace ;;
  *) echo "build.sh: IKQ_IMAGE_PROFILE must be release or debug" >&2; exit 2 ;;
esac
zenohd="$(bash deploy/zenoh/zenohd.sh)"

# 3. Python: the messages generated from proto/ (they travel with the package).
if [[ ! -x .venv/bin/python ]]; then
  IKQ_VIZ=0 bash scripts/setup.sh
fi
.venv/bin/python -c "from ikq_sim.proto.generate import main; main()" > /dev/null
protobuf="$(.venv/bin/python -c 'import google.protobuf as p; print(p.__version__)')"

# 4. Staging directories (the build contexts), then the images.
stage="deploy/.build"
rm -rf "$stage"
mkdir -p "$stage/services/bin" "$stage/python/bin" "$stage/python/ikq"
cp "$target/$profile"/{ikq-registry,ikq-corrector,ikq-orchestrator,ikq-alive} "$zenohd" \
  "$stage/services/bin/"
cp -r experiments "$stage/services/experiments"
cp "$target/$profile/ikq-alive" "$stage/python/bin/"
mkdir -p "$stage/python/ca"
cp /usr/local/share/ca-certificates/*.crt "$stage/python/ca/" 2>/dev/null || true
# -h: the package's links to scenarios/, the model and proto/ travel as the files they name.
tar -c -h --exclude '__pycache__' --exclude '*.egg-info' --exclude tests python-sim \
  | tar -x -C "$stage/python/ikq/"
cp -r experiments "$stage/python/ikq/experiments"
.venv/bin/python - "$protobuf" > "$stage/python/requirements.txt" <<'EOF'
import sys, tomllib
deps = tomllib.load(open("python-sim/pyproject.toml", "rb"))["project"]["dependencies"]
print("\n".join(d for d in deps if not d.startswith("protobuf")))
print(f"protobuf=={sys.argv[1]}")
EOF
# PyPI has evdev (robosuite -> pynput -> evdev) only as source: build its wheel here, with the
# host's compiler, at the version the project's venv resolved, and let the image use it.
evdev="$(.venv/bin/python -c 'import importlib.metadata as m; print(m.version("evdev"))')"
mkdir -p "$stage/python/wheels"
python3 -m pip wheel --quiet --no-deps "evdev==$evdev" -w "$stage/python/wheels"
# The corrector's Python module, from the same sources as the services' binaries: the worker runs
# the shield in-process with it and draws the trace's planned-against volume. A file of its own,
# installed by path (never resolved against an index).
mkdir -p "$stage/python/module"
case "$profile" in
  release) .venv/bin/maturin build --quiet --release -m services/pyikinqp/Cargo.toml -o "$stage/python/module" ;;
  debug) .venv/bin/maturin build --quiet -m services/pyikinqp/Cargo.toml -o "$stage/python/module" ;;
esac
{ grep -v '^pytest' python-sim/viz-requirements.txt; echo "protobuf==$protobuf"; } \
  > "$stage/python/viz-requirements.txt"

build() {  # name dockerfile context
  echo "build.sh: $1:$tag"
  local tags=(-t "$1:$tag")
  [[ -n "${IKQ_TAG:-}" ]] || tags+=(-t "$1:latest")
  docker build --build-arg "BASE=$base" "${tags[@]}" \
    -f "deploy/images/$2" "$3" > "$stage/$1.log" 2>&1 || { tail -30 "$stage/$1.log" >&2; exit 1; }
}
build ikq-services services.Dockerfile "$stage/services"
build ikq-worker worker.Dockerfile "$stage/python"
build ikq-rerun rerun.Dockerfile "$stage/python"
echo "build.sh: images ikq-services, ikq-worker, ikq-rerun tagged $tag${IKQ_TAG:+ only}"
