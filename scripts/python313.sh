#!/usr/bin/env bash
# Print the path of a working Python 3.13 (for lerobot 0.7; README, "Use with your LeRobot"), building
# one where the machine has none. Tried in this order, the first that runs wins:
#   1. `python3.13` on PATH (Debian 13 has it; a pyenv shim of a version that is not selected exits
#      nonzero and is skipped);
#   2. an earlier build of this script in $SIRIUS_PYTHON313_CACHE (default
#      ~/.cache/lerobot-sirius/python3.13), outside the clone so every clone shares it;
#   3. a new build there of CPython from Debian 13's (trixie) source package, whose .orig.tar.xz is
#      CPython's own source tree; Debian 12's -dev packages are enough (about 5 min on 2 cores). The
#      trixie source index goes to a temporary apt state, so the machine's apt setup is not touched.
# Progress goes to stderr and the build log to <cache>.log; stdout is only the interpreter's path.
set -euo pipefail

cache="${SIRIUS_PYTHON313_CACHE:-$HOME/.cache/lerobot-sirius/python3.13}"
build_packages=(build-essential xz-utils libssl-dev libsqlite3-dev liblzma-dev libbz2-dev libffi-dev
  libreadline-dev zlib1g-dev libncurses-dev uuid-dev)
# The modules a LeRobot environment needs from the standard library (pip needs ssl, datasets sqlite3
# and lzma, torch ctypes).
check_modules="import ssl, sqlite3, lzma, bz2, ctypes, readline, zlib, uuid"

if python3.13 -c "$check_modules" >/dev/null 2>&1; then
  command -v python3.13
  exit 0
fi
if [ -f "$cache/.complete" ] && "$cache/bin/python3.13" -c "$check_modules" >/dev/null 2>&1; then
  echo "$cache/bin/python3.13"
  exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
  echo "python313.sh: no python3.13 here and no apt-get to fetch its source; install Python >= 3.12" >&2
  exit 1
fi
missing=()
for package in "${build_packages[@]}"; do
  dpkg -s "$package" >/dev/null 2>&1 || missing+=("$package")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" != 0 ]; then
    echo "python313.sh: building Python 3.13 needs: sudo apt-get install ${missing[*]}" >&2
    exit 1
  fi
  echo "python313.sh: installing build packages: ${missing[*]}" >&2
  DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
chmod 755 "$work"  # apt downloads as its own user
mkdir -p "$work/lists/partial"
# The machine's own Debian mirror (the first archive apt knows whose release is Debian's main one, not
# its security archive): every Debian mirror carries trixie's sources too.
mirror=$(apt-cache policy 2>/dev/null | awk '
  $1 ~ /^[0-9]+$/ && $2 ~ /^(https?|file):/ { uri = $2; next }
  $1 == "release" && uri != "" && /o=Debian,/ && /l=Debian,/ { print uri; exit }
  { uri = "" }')
if [ -z "$mirror" ]; then
  echo "python313.sh: apt knows no Debian archive (apt-cache policy) to fetch python3.13's source from; install Python >= 3.12" >&2
  exit 1
fi
echo "deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] $mirror trixie main" >"$work/trixie.list"
apt_options=(-o "Dir::Etc::sourcelist=$work/trixie.list" -o "Dir::Etc::sourceparts=-"
  -o "Dir::State::Lists=$work/lists" -o "APT::Get::List-Cleanup=0")
echo "python313.sh: fetching Debian 13's python3.13 source package" >&2
apt-get "${apt_options[@]}" update -qq >&2
(cd "$work" && apt-get "${apt_options[@]}" source --download-only -qq python3.13 >&2)
tarball=$(find "$work" -maxdepth 1 -name 'python3.13_*.orig.tar.xz' | head -n 1)
if [ -z "$tarball" ]; then
  echo "python313.sh: the python3.13 source package has no .orig.tar.xz" >&2
  exit 1
fi
tar -xJf "$tarball" -C "$work"
source_dir=$(find "$work" -mindepth 1 -maxdepth 1 -type d -name 'Python-3.13*' | head -n 1)

log="$cache.log"
mkdir -p "$(dirname "$cache")"
rm -rf "$cache"
echo "python313.sh: building $(basename "$tarball") into $cache (log: $log)" >&2
start=$(date +%s)
if ! (cd "$source_dir" && ./configure --prefix="$cache" && make -j"$(nproc)" && make install) >"$log" 2>&1; then
  echo "python313.sh: the build failed; see $log" >&2
  exit 1
fi
if ! "$cache/bin/python3.13" -c "$check_modules" >>"$log" 2>&1; then
  echo "python313.sh: the new Python lacks a standard module ($check_modules); see $log" >&2
  exit 1
fi
touch "$cache/.complete"
echo "python313.sh: built in $(($(date +%s) - start)) s" >&2
echo "$cache/bin/python3.13"
