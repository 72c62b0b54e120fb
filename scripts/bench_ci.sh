#!/usr/bin/env bash
# CI from nothing, timed: a fresh clone of this repository's HEAD runs `bash .ci/run` with no virtual
# environment of its dependency key, no built Python 3.13 (a cache folder of its own) and, with
# --remove-system-packages (root, apt), without libosmesa6 and FFmpeg's libraries, which a fresh
# machine lacks and scripts/install.sh installs again. Prints the parts and writes OUT/ci.json.
#   bash scripts/bench_ci.sh OUT [--remove-system-packages]
# The venvs it builds stay in the usual cache (SIRIUS_VENV_CACHE), so later CI runs reuse them; a key
# that already has venvs there is refused, since the run would not build them.
set -uo pipefail
out=${1:?usage: bash scripts/bench_ci.sh OUT [--remove-system-packages]}
repo=$(cd "$(dirname "$0")/.." && pwd)
cache="${SIRIUS_VENV_CACHE:-$HOME/.cache/lerobot-sirius}"
key=$(cd "$repo" && cat pyproject.toml plugin/pyproject.toml scripts/install.sh | sha256sum | cut -c1-16)
if [ -e "$cache/venv-$key" ] || [ -e "$cache/venv313-$key" ]; then
  echo "bench_ci.sh: $cache already holds the venvs of key $key; remove them to time CI from nothing" >&2
  exit 2
fi
if [ -e "$out" ]; then
  echo "bench_ci.sh: $out exists; name a folder that does not" >&2
  exit 2
fi
mkdir -p "$out"
if [ "${2:-}" = --remove-system-packages ]; then
  DEBIAN_FRONTEND=noninteractive apt-get remove -y -qq libosmesa6 ffmpeg libavutil57 libavcodec59 \
    libavformat59 libavfilter8 libavdevice59 libswscale6 libswresample4 libpostproc56 >"$out/apt_remove.log" 2>&1
fi
start=$(date +%s)
git clone -q "file://$repo" "$out/repo"
clone_s=$(($(date +%s) - start))
(cd "$out/repo" && SIRIUS_PYTHON313_CACHE="$out/python3.13" bash .ci/run) >"$out/ci.log" 2>&1
rc=$?
total_s=$(($(date +%s) - start))
python3 - "$out" "$rc" "$clone_s" "$total_s" "$(git -C "$repo" rev-parse HEAD)" <<'EOF'
import json, re, sys
from pathlib import Path

out, rc, clone_s, total_s, commit = Path(sys.argv[1]), *map(int, sys.argv[2:5]), sys.argv[5]
log = (out / "ci.log").read_text(errors="replace")
legs = [{"passed": int(m[1]), "skipped": int(m[2] or 0), "pytest_s": float(m[3])}
        for m in re.finditer(r"= (\d+) passed(?:, (\d+) skipped)?.* in ([\d.]+)s", log)]
built = re.search(r"python313.sh: built in (\d+) s", log)
result = {
    "commit": commit, "rc": rc, "clone_s": clone_s, "total_s": total_s,
    "python313_build_s": int(built[1]) if built else None,
    "system_packages_installed": re.findall(r"installing system packages: (.*)", log),
    "legs": dict(zip(["python3.11 lerobot 0.4.4", "python3.13 lerobot 0.7"], legs)),
    "install_and_ruff_s": total_s - clone_s - sum(leg["pytest_s"] for leg in legs),
}
(out / "ci.json").write_text(json.dumps(result, indent=1))
print(f"CI from nothing at {commit[:7]}: rc {rc}, {total_s / 60:.1f} min in all (clone {clone_s} s)")
for name, leg in result["legs"].items():
    print(f"  {name}: {leg['passed']} passed, {leg['skipped']} skipped, {leg['pytest_s'] / 60:.1f} min")
print(f"  installs and ruff: {result['install_and_ruff_s'] / 60:.1f} min (Python 3.13 built in {result['python313_build_s']} s, beside the 3.11 venv)")
EOF
exit "$rc"
