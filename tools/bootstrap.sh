#!/usr/bin/env bash
# Sets up what this checkout needs, idempotently: missing apt packages, the project venv (.venv) from the
# pinned requirement files, the core library. Does nothing that is already done: `make` calls it only when
# one of its inputs changed.
set -euo pipefail
cd "$(dirname "$0")/.."

apt_log="${TMPDIR:-/tmp}/poulbot-apt.log"
log() { printf '[bootstrap] %s\n' "$*"; }

# --- apt packages -----------------------------------------------------------------------------------------
missing_apt_packages() {
  local pkg
  for pkg in $(grep -v '^\s*#' apt-packages.txt | awk 'NF {print $1}') "$@"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q '^install ok installed$' || echo "$pkg"
  done
}

install_apt_packages() {
  local missing
  missing=$(missing_apt_packages "$@" | tr '\n' ' ')
  [ -z "${missing// /}" ] && return 0
  if ! command -v apt-get >/dev/null; then
    log "missing system packages: $missing; this is not a Debian/Ubuntu machine: install them by hand."
    exit 1
  fi
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then sudo="sudo"; else
      log "missing system packages: $missing; run as root: apt-get install -y $missing"; exit 1
    fi
  fi
  log "installing system packages: $missing (apt log: $apt_log)"
  if ! { $sudo apt-get update && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends \
           $missing; } >"$apt_log" 2>&1; then
    tail -n 20 "$apt_log"; log "apt-get failed for: $missing (full log: $apt_log)"; exit 1
  fi
}

# --- Python: the rclpy wheels exist for CPython 3.10, 3.11 and 3.12 ------------------------------------------
pick_python() {
  local candidate
  for candidate in python3 python3.12 python3.11 python3.10; do
    command -v "$candidate" >/dev/null || continue
    if "$candidate" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 12) else 1)'; then
      command -v "$candidate"; return 0
    fi
  done
  return 1
}

# npm: Debian ships it apart from nodejs, NodeSource's nodejs includes it (and conflicts with Debian's npm),
# so it is asked for only when there is no npm command.
npm_apt=()
command -v npm >/dev/null 2>&1 || npm_apt=(npm)

if [ "${1:-}" = "--system-only" ]; then install_apt_packages "${npm_apt[@]}"; exit 0; fi

extra_apt=("${npm_apt[@]}")
if [ -n "${POULBOT_PYTHON:-}" ]; then
  # Asked for by name: that one or a clear refusal, never a silent fallback.
  if ! "$POULBOT_PYTHON" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 12) else 1)' 2>/dev/null; then
    log "POULBOT_PYTHON=$POULBOT_PYTHON is not a working CPython 3.10-3.12 (the rclpy wheels need one)"; exit 1
  fi
  python=$(command -v "$POULBOT_PYTHON")
else python=$(pick_python) || {
  log "no CPython 3.10-3.12 found; installing Debian's python3"
  install_apt_packages python3 python3-venv python3-dev
  python=$(pick_python) || { log "no CPython 3.10-3.12 available: install one and set POULBOT_PYTHON"; exit 1; }
}
fi
pyver=$("$python" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
# A distribution's Python needs its venv and headers packages (rosidl compiles a C extension against Python.h).
if ! "$python" -c 'import ensurepip' 2>/dev/null; then extra_apt+=("python${pyver}-venv"); fi
if [ ! -f "$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')/Python.h" ]; then
  extra_apt+=("python${pyver}-dev")
fi
install_apt_packages "${extra_apt[@]}"

# --- the venv ---------------------------------------------------------------------------------------------
if [ -x .venv/bin/python ] && ! .venv/bin/python -c 'import sys' 2>/dev/null; then
  log "the existing .venv is broken (its Python moved?): recreating it"; rm -rf .venv
fi
if [ ! -x .venv/bin/python ]; then
  log "creating .venv with $python ($pyver)"
  "$python" -m venv .venv
fi
log "installing pinned Python packages into .venv"
.venv/bin/python -m pip install --quiet --upgrade 'pip>=23.2'
.venv/bin/python -m pip install --quiet -r requirements.txt -c constraints.txt
.venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e src/poulbot
log "venv ready: $(.venv/bin/python --version), $(du -sh .venv | cut -f1)"
