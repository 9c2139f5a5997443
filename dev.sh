#!/usr/bin/env bash
# Kasumi developer entry point. Every command first installs what is missing.
#   ./dev.sh setup          create .venv (Python 3.11, pinned deps, bpy 4.5) and install Kasumi
#   ./dev.sh demo [ARGS]    the main job: the paper's Figure 1 from the bundled sample scene
#   ./dev.sh test [ARGS]    the whole test suite (core, Blender 4.5 and 5.0, clean-room install)
#   ./dev.sh build          the installable extension zips (one per platform) in dist/
#   ./dev.sh bench NAME     a benchmark: estimate | composite | recomposite
#   ./dev.sh kasumi ARGS    the kasumi CLI inside .venv
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$PWD

find_python() {
  for p in python3.11 python3; do
    if command -v "$p" >/dev/null 2>&1 && "$p" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      echo "$p"; return 0
    fi
  done
  if command -v apt-get >/dev/null 2>&1; then
    echo "Python 3.11 not found; installing it with apt-get (bpy needs 3.11)" >&2
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update -qq >&2 && $SUDO apt-get install -y -qq python3.11 python3.11-venv >&2
    command -v python3.11 >/dev/null && { echo python3.11; return 0; }
  fi
  echo "error: Kasumi needs Python 3.11 (the bpy wheel is built for it); install python3.11 and python3.11-venv" >&2
  exit 2
}

# make_venv DIR REQUIREMENTS [editable]: (re)create DIR only when the pins changed.
make_venv() {
  local dir=$1 req=$2 editable=${3:-}
  local stamp="$dir/.kasumi-stamp" want log
  want=$(cat "$req" requirements/core.txt pyproject.toml 2>/dev/null | sha256sum | cut -c1-16)
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then return 0; fi
  echo "== setting up $dir from $req (first run downloads ~0.5 GB)" >&2
  local py; py=$(find_python)
  if ! "$dir/bin/python" -m pip --version >/dev/null 2>&1; then rm -rf "$dir"; "$py" -m venv "$dir"; fi
  log="$dir/.kasumi-setup.log"
  {
    "$dir/bin/python" -m pip install --disable-pip-version-check --upgrade pip &&
    "$dir/bin/python" -m pip install --disable-pip-version-check -r "$req" &&
    if [ -n "$editable" ]; then "$dir/bin/python" -m pip install --disable-pip-version-check --no-deps -e .; fi
  } >"$log" 2>&1 || { tail -20 "$log" >&2; echo "error: installing into $dir failed (log: $log)" >&2; exit 2; }
  echo "$want" > "$stamp"
}

setup()      { make_venv .venv requirements/bpy45.txt editable; }
setup_test() {
  setup
  make_venv .venv-bpy50 requirements/bpy50.txt editable
  make_venv .venv-bpy42 requirements/bpy42.txt editable
  make_venv .venv-clean requirements/cleanroom.txt
}

cmd=${1:-help}; shift || true
case "$cmd" in
  setup) setup_test; echo "ready: .venv (bpy 4.5), .venv-bpy50 (bpy 5.0), .venv-bpy42 (bpy 4.2), .venv-clean" ;;
  demo)  setup; exec .venv/bin/python sample_scenes/main_job.py "$@" ;;
  test)
    setup_test
    export KASUMI_BPY50_PYTHON="$ROOT/.venv-bpy50/bin/python" KASUMI_BPY42_PYTHON="$ROOT/.venv-bpy42/bin/python" \
           KASUMI_CLEAN_PYTHON="$ROOT/.venv-clean/bin/python"
    exec .venv/bin/python -m pytest "$@" ;;
  build) setup; exec .venv/bin/python tools/build_extension.py "$@" ;;
  bench) setup; exec .venv/bin/kasumi bench "$@" ;;
  kasumi) setup; exec .venv/bin/kasumi "$@" ;;
  *) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; [ "$cmd" = help ] || exit 2 ;;
esac
