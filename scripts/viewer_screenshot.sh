#!/usr/bin/env bash
# A screenshot of rerun's native viewer opening a recording with its default layout, on a virtual X
# display (how docs/viewer.png, shown in the README, was made).
#
#   bash scripts/viewer_screenshot.sh outputs/rounds/quickstart/rounds.rrd docs/viewer.png
#
# Not part of the set-up or the tests: it needs a virtual X display, ImageMagick and a software Vulkan
# driver for the viewer on a machine without a GPU (Debian: apt-get install xvfb imagemagick
# mesa-vulkan-drivers), and rerun-sdk's viewer from the project's environment. It runs with an empty
# state folder, so a layout saved by an earlier viewer session cannot stand in for the recording's
# default one.
set -euo pipefail
for tool in Xvfb import convert rerun; do
  command -v "$tool" >/dev/null || {
    echo "viewer_screenshot.sh: $tool not found; apt-get install xvfb imagemagick mesa-vulkan-drivers," \
      "and activate the project's environment for rerun" >&2
    exit 1
  }
done
rrd=${1:?usage: viewer_screenshot.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT] [SECONDS]}
out=${2:?usage: viewer_screenshot.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT] [SECONDS]}
size=${3:-1600x1000}
wait_s=${4:-35}
display=:$((90 + RANDOM % 9))
state=$(mktemp -d)
Xvfb "$display" -screen 0 "${size}x24" >/dev/null 2>&1 &
xvfb=$!
trap 'kill "$viewer" "$xvfb" 2>/dev/null || true; rm -rf "$state"' EXIT
sleep 2
HOME=$state XDG_DATA_HOME=$state DISPLAY=$display rerun --port $((9877 + RANDOM % 100)) --window-size "$size" "$rrd" >/dev/null 2>&1 &
viewer=$!
sleep "$wait_s"
DISPLAY=$display import -window root png:- | convert - -strip "PNG8:$out"  # 256 colours: a quarter of the size
echo "wrote $out"
