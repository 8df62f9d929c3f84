#!/usr/bin/env bash
# A screenshot of the rerun viewer on a recorded run, taken headless: the native viewer under
# Xvfb (software Vulkan: llvmpipe), with rerun's own --screenshot-to, while the pointer is kept
# in the 3D view's empty sky (no hover tooltip over a plot). Needs Debian's xvfb, xdotool,
# imagemagick and mesa-vulkan-drivers (apt-get install xvfb xdotool imagemagick
# mesa-vulkan-drivers).
#   scripts/rerun_screenshot.sh RUN.rrd OUT.png
set -euo pipefail
cd "$(dirname "$0")/.."
rrd="${1:?usage: rerun_screenshot.sh RUN.rrd OUT.png}"
out="${2:?usage: rerun_screenshot.sh RUN.rrd OUT.png}"
display=":$((90 + RANDOM % 9))"
Xvfb "$display" -screen 0 1600x900x24 >/dev/null 2>&1 &
xvfb=$!
raw="$(mktemp --suffix .png)"
pointer=""
trap 'kill $pointer $xvfb 2>/dev/null || true; rm -f "$raw" "$raw.log"' EXIT
sleep 2
export DISPLAY="$display"
# the pointer: wherever the window puts it, moved back to the sky every 0.2 s
(while true; do xdotool mousemove 1590 140 >/dev/null 2>&1 || true; sleep 0.2; done) &
pointer=$!
# RUST_LOG=error: the viewer shows its warnings (running inside Docker, a software rasterizer)
# as pop-ups over the views; they say nothing about the run
RUST_LOG=error timeout 180 .venv-viz/bin/rerun --port auto --window-size 1600x900 \
  --screenshot-to "$raw" "$rrd" > "$raw.log" 2>&1 || { cat "$raw.log" >&2; exit 1; }
convert "$raw" -resize 1600x900 "$out"
echo "rerun_screenshot: wrote $out"
