#!/usr/bin/env bash
# Idempotent setup: creates .venv, installs the pinned set (requirements.txt) and this package.
# Usage: scripts/setup.sh            (or `source scripts/setup.sh` to also activate the venv)
# Re-runs are cheap: the install is skipped while requirements.txt and setup.py are unchanged.
set -eo pipefail
case "${1:-}" in
  -h|--help)
    echo "usage: scripts/setup.sh   (or: source scripts/setup.sh)"
    echo "Create .venv, install requirements.txt (pinned) and this package, Debian chromium."
    # shellcheck disable=SC2317
    return 0 2>/dev/null || exit 0 ;;
esac
_hmppi_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_hmppi_venv="${HMPPI_VENV:-$_hmppi_root/.venv}"
_hmppi_py="${PYTHON:-python3}"

if [ ! -x "$_hmppi_venv/bin/python" ]; then
  echo "[setup] creating $_hmppi_venv"
  "$_hmppi_py" -m venv "$_hmppi_venv"
fi
_hmppi_stamp="$_hmppi_venv/.hmppi_installed"
_hmppi_hash="$(cat "$_hmppi_root/requirements.txt" "$_hmppi_root/setup.py" "$_hmppi_root/package.xml" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$_hmppi_stamp" ] || [ "$(cat "$_hmppi_stamp")" != "$_hmppi_hash" ]; then
  echo "[setup] installing pinned dependencies (torch==2.13.0 CPU build)"
  "$_hmppi_venv/bin/python" -m pip install -q --disable-pip-version-check -r "$_hmppi_root/requirements.txt" 2> >(grep -v "is ignored: it is neither" >&2)
  "$_hmppi_venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps -e "$_hmppi_root"
  # An editable install does not place data_files: register the package in the ament index by
  # hand so get_package_share_directory('hmppi_ros') finds config/ and urdf/ in the source tree.
  mkdir -p "$_hmppi_venv/share/ament_index/resource_index/packages"
  touch "$_hmppi_venv/share/ament_index/resource_index/packages/hmppi_ros"
  ln -sfn "$_hmppi_root" "$_hmppi_venv/share/hmppi_ros"
  if ! grep -q AMENT_PREFIX_PATH "$_hmppi_venv/bin/activate"; then
    printf '\nexport AMENT_PREFIX_PATH="$VIRTUAL_ENV"\n' >> "$_hmppi_venv/bin/activate"
  fi
  echo "$_hmppi_hash" > "$_hmppi_stamp"
fi
# Debian's chromium renders hmppi view's page in the browser tests; installed once, as root.
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 \
    && [ "$(id -u)" = 0 ]; then
  echo "[setup] installing chromium (browser test of hmppi view)"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
    >/dev/null 2>&1 || echo "[setup] chromium not installed: the browser test will skip" >&2
fi
export AMENT_PREFIX_PATH="$_hmppi_venv"
export PATH="$_hmppi_venv/bin:$PATH"
export VIRTUAL_ENV="$_hmppi_venv"
