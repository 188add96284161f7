#!/usr/bin/env bash
# colcon build of the workspace with the project venv (called by `make build`; colcon.meta holds the
# per-package settings). Extra arguments go to colcon, e.g. tools/build.sh --packages-select poulbot_msgs
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
. .venv/bin/activate
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"   # gotcha 1: ament must see the wheels' prefix
# Discard the stale environment of an earlier overlay, so that colcon does not chain a removed install space.
unset COLCON_PREFIX_PATH CMAKE_PREFIX_PATH
# The web monitor's page loads three.js from poulbot_monitor/web/node_modules: npm ci installs it from the lock
# file, again only when package-lock.json changed (its hash is kept beside the install).
web=poulbot_monitor/web
lock_hash=$(sha256sum "$web/package-lock.json" | cut -d' ' -f1)
if [ "$(cat "$web/node_modules/.poulbot-lock.sha256" 2>/dev/null)" != "$lock_hash" ]; then
  if ! command -v npm >/dev/null; then
    echo "tools/build.sh: npm is missing; the web monitor needs it to install three.js: install Node.js with npm" \
         "(Debian: apt-get install nodejs npm)" >&2
    exit 1
  fi
  (cd "$web" && npm ci --no-audit --no-fund --loglevel=error)
  echo "$lock_hash" >"$web/node_modules/.poulbot-lock.sha256"
fi
colcon --log-base log build --symlink-install --metas colcon.meta \
  --base-paths poulbot_msgs poulbot_vision poulbot_tracking poulbot_behavior poulbot_monitor poulbot_sim poulbot_audio \
  --event-handlers console_cohesion- summary+ "$@"
