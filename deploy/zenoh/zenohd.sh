#!/usr/bin/env bash
# Print the path of a zenohd at the services' zenoh version, building it once from crates.io
# (`cargo install zenohd@<version> --locked`, into deploy/.tools; several minutes cold).
#   IKQ_ZENOHD   use this binary instead (its version must match)
set -euo pipefail
cd "$(dirname "$0")/../.."
export PATH="$HOME/.cargo/bin:$PATH"
version="$(awk '/^name = "zenoh"$/ {getline; gsub(/[^0-9.]/, ""); print; exit}' Cargo.lock)"
tools="$PWD/deploy/.tools"
zenohd="${IKQ_ZENOHD:-$tools/bin/zenohd}"
if [[ -z "${IKQ_ZENOHD:-}" && "$("$zenohd" --version 2>/dev/null || true)" != *"$version"* ]]; then
  echo "zenohd.sh: cargo install zenohd@$version (once; several minutes)" >&2
  cargo install --quiet --locked --root "$tools" \
    --target-dir "${CARGO_TARGET_DIR:-$PWD/target}/zenohd" "zenohd@$version" >&2
fi
if [[ "$("$zenohd" --version 2>/dev/null || true)" != *"$version"* ]]; then
  echo "zenohd.sh: $zenohd is not zenohd $version" >&2
  exit 2
fi
echo "$zenohd"
