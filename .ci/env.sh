#!/usr/bin/env bash
# Source this file: creates (when missing) and activates the project venv in .venv, with the
# pinned dependencies of .ci/requirements.txt, and exports the ROS environment the package needs.
_here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_venv="${BIPED_VENV:-$_here/.venv}"
_req="$_here/.ci/requirements.txt"
_stamp="$_venv/.requirements.sha256"
_want="$(sha256sum "$_req" | cut -d' ' -f1)"
if [ ! -x "$_venv/bin/python" ] || [ "$(cat "$_stamp" 2>/dev/null)" != "$_want" ]; then
  echo "[env] creating/updating $_venv from .ci/requirements.txt ..." >&2
  python3 -m venv "$_venv" || return 1 2>/dev/null || exit 1
  "$_venv/bin/python" -m pip install -q --upgrade pip >&2 || true
  "$_venv/bin/python" -m pip install -q -r "$_req" >&2 || { echo "[env] pip install failed" >&2; return 1 2>/dev/null || exit 1; }
  echo "$_want" > "$_stamp"
fi
# shellcheck disable=SC1091
source "$_venv/bin/activate"
export AMENT_PREFIX_PATH="$_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONPATH="$_here${PYTHONPATH:+:$PYTHONPATH}"
export MPLBACKEND=Agg
unset _here _venv _req _stamp _want
