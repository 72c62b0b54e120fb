#!/usr/bin/env bash
# Install lerobot-sirius (editable) with its dev extras into the active Python environment, and the
# system libraries it needs where this machine can install them (Debian/Ubuntu with apt, as root):
#   libosmesa6  headless OpenGL, for camera observations (MUJOCO_GL=osmesa)
#   ffmpeg      FFmpeg's shared libraries, which torchcodec (LeRobot's default video decoder) loads
# Without apt or root it installs nothing system-wide and prints one line naming what to install;
# video decoding then falls back to PyAV, whose wheels bundle FFmpeg (docs/architecture.md, "Video").
# The active Python picks the LeRobot (pyproject.toml's environment markers): 3.11 gets lerobot 0.4.4,
# 3.12 and later lerobot 0.7.x; a LeRobot 0.7 already installed there is kept (README, "Use with your
# LeRobot").
# robosuite 1.5.1 depends on opencv-python while lerobot depends on opencv-python-headless;
# both install the same `cv2` package, so we remove the GUI build and reinstall the headless one.
set -euo pipefail
cd "$(dirname "$0")/.."

missing_system_packages() {
  local missing=()
  dpkg -s libosmesa6 >/dev/null 2>&1 || missing+=(libosmesa6)
  ldconfig -p 2>/dev/null | grep -q 'libavutil\.so' || missing+=(ffmpeg)
  echo "${missing[@]}"
}

if command -v dpkg >/dev/null 2>&1; then
  missing=$(missing_system_packages)
  if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      echo "installing system packages: $missing"
      export DEBIAN_FRONTEND=noninteractive
      # CI builds Python 3.13 beside this (.ci/run), whose build packages may take apt's lock first.
      apt-get -o DPkg::Lock::Timeout=600 update -qq >/dev/null
      # shellcheck disable=SC2086
      apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends $missing >/dev/null
    else
      echo "lerobot-sirius: please install the system packages '$missing' (sudo apt-get install $missing); until then cameras cannot render and videos decode with PyAV"
    fi
  fi
fi

if ! python -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "lerobot-sirius: needs Python >= 3.11 (3.11: lerobot 0.4.4; 3.12 and later: lerobot 0.7), not $(python --version)" >&2
  exit 1
fi
python -m pip install --upgrade "pip>=24" >/dev/null
python -m pip install -e ".[dev]" "$@"
# LeRobot's tools discover plugins by distribution name (lerobot_policy_*): see plugin/pyproject.toml.
python -m pip install --no-deps -e plugin >/dev/null
if python -m pip show opencv-python >/dev/null 2>&1; then
  python -m pip uninstall -y opencv-python
  headless=$(python -m pip show opencv-python-headless | awk '/^Version:/{print $2}')
  python -m pip install --force-reinstall --no-deps "opencv-python-headless==${headless}"
fi
python -c "import cv2, lerobot, robosuite, mujoco; print('cv2', cv2.__version__, '| lerobot', lerobot.__version__, '| mujoco', mujoco.__version__)"
