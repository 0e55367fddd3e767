# Sourced by the scripts in this folder: makes (once) and activates the checkout's .venv with the
# package and its dependencies installed, and keeps DDS on this machine.
# Usage: source scripts/env.sh
_gn_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_gn_venv="${GAZE_NAV_VENV:-$_gn_root/.venv}"
if [ ! -x "$_gn_venv/bin/python" ]; then
  _gn_python="$(command -v python3.11 || command -v python3.12 || command -v python3)"
  "$_gn_python" -m venv "$_gn_venv"
  "$_gn_venv/bin/python" -m pip install --quiet --upgrade pip
fi
# Re-install on every call (a few seconds) so the venv always matches the checkout.
"$_gn_venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  -r "$_gn_root/requirements-ros.txt" "$_gn_root[tools,test]"
# shellcheck disable=SC1091
source "$_gn_venv/bin/activate"
export AMENT_PREFIX_PATH="$_gn_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# One DDS domain per checkout (10..99 from a hash of its path), so every terminal that sources this file
# sees the same graph; an exported ROS_DOMAIN_ID wins.
_gn_domain="$(( $(printf '%s' "$_gn_root" | cksum | cut -d' ' -f1) % 90 + 10 ))"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$_gn_domain}"
if [ -z "${GAZE_NAV_ENV_QUIET:-}" ]; then
  echo "gaze_nav env: ROS_DOMAIN_ID=$ROS_DOMAIN_ID (checkout default $_gn_domain), RMW $RMW_IMPLEMENTATION" >&2
fi
export PYTHONUNBUFFERED=1
unset _gn_python _gn_domain
