#!/usr/bin/env bash
# Install lerobot-sirius (editable) with its dev extras into the active Python environment.
# robosuite 1.5.1 depends on opencv-python while lerobot 0.4.4 depends on opencv-python-headless;
# both install the same `cv2` package, so we remove the GUI build and reinstall the headless one.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --upgrade "pip>=24" >/dev/null
python -m pip install -e ".[dev]" "$@"
if python -m pip show opencv-python >/dev/null 2>&1; then
  python -m pip uninstall -y opencv-python
  headless=$(python -m pip show opencv-python-headless | awk '/^Version:/{print $2}')
  python -m pip install --force-reinstall --no-deps "opencv-python-headless==${headless}"
fi
python -c "import cv2, lerobot, robosuite, mujoco; print('cv2', cv2.__version__, '| lerobot', lerobot.__version__, '| mujoco', mujoco.__version__)"
