#!/usr/bin/env bash
# A screenshot of the rerun viewer on a recorded run, taken headless: the native viewer under
# Xvfb (software Vulkan: llvmpipe), with rerun's own --screenshot-to. Needs Debian's xvfb,
# xdotool, imagemagick and mesa-vulkan-drivers (apt-get install xvfb xdotool imagemagick
# mesa-vulkan-drivers).
#   scripts/rerun_screenshot.sh RUN.rrd OUT.png
set -euo pipefail
cd "$(dirname "$0")/.."
rrd="${1:?usage: rerun_screenshot.sh RUN.rrd OUT.png}"
out="${2:?usage: rerun_screenshot.sh RUN.rrd OUT.png}"
display=":$((90 + RANDOM % 9))"
Xvfb "$display" -screen 0 1600x900x24 >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true' EXIT
sleep 2
export DISPLAY="$display"
xdotool mousemove 5 895  # keep the pointer (and its hover tooltip) off the views
raw="$(mktemp --suffix .png)"
timeout 180 .venv-viz/bin/rerun --port auto --window-size 1600x900 --screenshot-to "$raw" "$rrd" \
  > "$raw.log" 2>&1 || { cat "$raw.log" >&2; exit 1; }
convert "$raw" -resize 1600x900 "$out"
rm -f "$raw" "$raw.log"
echo "rerun_screenshot: wrote $out"
