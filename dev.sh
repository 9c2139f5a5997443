#!/usr/bin/env bash
# Kasumi developer entry point. Every command first installs what is missing.
#   ./dev.sh setup          create every venv (pinned requirements/*.txt) and install Kasumi
#   ./dev.sh demo [ARGS]    the main job: the paper's Figure 1 from the bundled sample scene
#   ./dev.sh test [ARGS]    lint, then the whole test suite: core on numpy 1.26 and 2, Blender
#                           4.2/4.5/5.0/5.3, clean-room installs of the built extension on both lines
#   ./dev.sh test --quick   the core suite on one line (.venv), without the Blender-side and slow tests
#   ./dev.sh test FILE...   only those files (pytest ARGS too), in only the venvs they need
#   ./dev.sh lint           ruff check, ruff format --check and mypy over core/ and the add-on (requirements/lint.txt)
#   ./dev.sh build [ARGS]   the installable extension zips (per platform and Blender line) in dist/
#   ./dev.sh bench NAME     a benchmark (benchmarks/): estimate | composite | recomposite | sequence
#   ./dev.sh kasumi ARGS    the kasumi CLI inside .venv
#
# Python lines (Blender's own): 3.11 + numpy 1.26 for Blender 4.2 LTS - 5.0; 3.13 + numpy 2 for
# Blender 5.1 - 5.3. Each interpreter is found on PATH (python3.X, python3) or as a pyenv version.
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$PWD

# The venvs: name, Python line, requirements file, whether Kasumi is installed editable.
VENVS=(
  ".venv         3.11 requirements/bpy45.txt        editable"   # main: bpy 4.5 LTS, numpy 1.26
  ".venv-bpy42   3.11 requirements/bpy42.txt        editable"   # bpy 4.2 LTS (the manifest's minimum)
  ".venv-bpy50   3.11 requirements/bpy50.txt        editable"   # bpy 5.0
  ".venv-bpy53   3.13 requirements/bpy53.txt        editable"   # bpy 5.3, numpy 2 (5.1/5.2 share it)
  ".venv-clean311 3.11 requirements/cleanroom311.txt -"         # only what Blender 4.5 ships
  ".venv-clean313 3.13 requirements/cleanroom313.txt -"         # only what Blender 5.3 ships
  ".venv-lint    3.11 requirements/lint.txt         -"          # ruff and mypy (./dev.sh lint)
)

# MYPY_GATES=0: mypy's findings on core/ are printed as a report and do not fail ./dev.sh lint (nor
# ./dev.sh test, nor CI). Flip it to 1 once `./dev.sh lint` reports 0 mypy errors: from then on a
# mypy finding fails like a ruff finding does. (A mypy crash or bad config fails either way.)
MYPY_GATES=1

# pytest-xdist workers per pytest run (0: no workers, everything in one process); a run of one FILE
# starts none unless KASUMI_JOBS is set.
JOBS=${KASUMI_JOBS:-2}

# find_python X.Y: print an interpreter of that version, or explain what is missing and exit 2.
find_python() {
  local want=$1 p root
  local check="import sys; sys.exit(sys.version_info[:2] != tuple(map(int, '$want'.split('.'))))"
  for p in "python$want" python3; do
    if command -v "$p" >/dev/null 2>&1 && "$p" -c "$check" >/dev/null 2>&1; then command -v "$p"; return 0; fi
  done
  root=${PYENV_ROOT:-}
  [ -n "$root" ] || root=$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")
  for p in $(ls -d "$root"/versions/"$want".*/bin/python"$want" 2>/dev/null | sort -V -r); do
    if "$p" -c "$check" >/dev/null 2>&1; then echo "$p"; return 0; fi
  done
  if [ "$want" = 3.11 ] && command -v apt-get >/dev/null 2>&1; then
    echo "Python 3.11 not found; installing it with apt-get (bpy 4.2-5.0 need 3.11)" >&2
    local sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
    $sudo apt-get update -qq >&2 && $sudo apt-get install -y -qq python3.11 python3.11-venv >&2 || true
    if command -v python3.11 >/dev/null 2>&1; then command -v python3.11; return 0; fi
  fi
  local why="bpy 4.2-5.0 are built for 3.11"; [ "$want" = 3.13 ] && why="bpy 5.1-5.3 are built for 3.13"
  echo "error: Kasumi needs Python $want ($why) and found none: looked for python$want and python3 on PATH" \
       "and for $root/versions/$want.*/bin/python$want. Install it (e.g. 'pyenv install $want'," \
       "or your distribution's python$want and python$want-venv packages) and run this again." >&2
  exit 2
}

# packaging_toml: the parts of pyproject.toml an editable install depends on ([build-system], [project*],
# [tool.setuptools*]); editing the tool settings (pytest, ruff, mypy) reinstalls nothing.
packaging_toml() {
  awk '/^\[/ { keep = ($0 ~ /^\[(build-system|project|tool\.setuptools)/) } keep' pyproject.toml
}

# make_venv DIR PYTHON-LINE REQUIREMENTS EDITABLE: (re)create DIR only when its pins changed.
make_venv() {
  local dir=$1 line=$2 req=$3 editable=$4
  local stamp="$dir/.kasumi-stamp" want log py
  want=$( { cat "$req" $(sed -n 's/^-r //p' "$req" | sed "s|^|requirements/|") 2>/dev/null
            if [ "$editable" = editable ]; then packaging_toml; fi; } | sha256sum | cut -c1-16)
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then return 0; fi
  echo "== setting up $dir (Python $line) from $req (a first run downloads about 0.5 GB)" >&2
  py=$(find_python "$line")
  if ! "$dir/bin/python" -c "$(printf 'import sys\nsys.exit(sys.version_info[:2] != (%s))' "${line/./, }")" \
       >/dev/null 2>&1 || ! "$dir/bin/python" -m pip --version >/dev/null 2>&1; then
    rm -rf "$dir"; "$py" -m venv "$dir"
  fi
  log="$dir/.kasumi-setup.log"
  {
    "$dir/bin/python" -m pip install --disable-pip-version-check --upgrade pip &&
    "$dir/bin/python" -m pip install --disable-pip-version-check --only-binary=:all: -r "$req" &&
    if [ "$editable" = editable ]; then "$dir/bin/python" -m pip install --disable-pip-version-check --no-deps -e .; fi
  } >"$log" 2>&1 || { tail -20 "$log" >&2; echo "error: installing $req into $dir failed (log: $log)" >&2; exit 2; }
  echo "$want" > "$stamp"
}

setup_one() {
  local spec
  for spec in "${VENVS[@]}"; do
    # shellcheck disable=SC2086
    set -- $spec
    if [ "$1" = "$WANT" ]; then make_venv "$1" "$2" "$3" "$4"; return; fi
  done
}
setup()     { WANT=.venv setup_one; }
setup_all() {
  local spec
  for spec in "${VENVS[@]}"; do
    # shellcheck disable=SC2086
    set -- $spec
    make_venv "$1" "$2" "$3" "$4"
  done
}

export_interpreters() {
  export KASUMI_BPY42_PYTHON="$ROOT/.venv-bpy42/bin/python" KASUMI_BPY50_PYTHON="$ROOT/.venv-bpy50/bin/python" \
         KASUMI_BPY53_PYTHON="$ROOT/.venv-bpy53/bin/python" \
         KASUMI_CLEAN311_PYTHON="$ROOT/.venv-clean311/bin/python" \
         KASUMI_CLEAN313_PYTHON="$ROOT/.venv-clean313/bin/python" KASUMI_REQUIRE_ALL_BLENDERS=1 \
         KASUMI_SKY_PYTHON="$ROOT/.venv/bin/python"
}

# lint: ruff (lint + format check) over the tree and mypy over core/; exit 1 on a finding (mypy's only
# with MYPY_GATES=1). mypy reads numpy's and OpenCV's types from .venv (--python-executable).
lint() {
  WANT=.venv-lint setup_one; setup
  local paths=(core addon tests tools sample_scenes) rc=0 mypy_rc=0
  [ -d benchmarks ] && paths+=(benchmarks)
  echo "== ruff check ${paths[*]}" >&2
  .venv-lint/bin/ruff check --output-format concise "${paths[@]}" || rc=1
  echo "== ruff format --check ${paths[*]}" >&2
  .venv-lint/bin/ruff format --check "${paths[@]}" || rc=1
  echo "== mypy core (pyproject.toml [tool.mypy])" >&2
  .venv-lint/bin/mypy --python-executable .venv/bin/python core || mypy_rc=$?
  echo "== mypy kasumi.addon (the add-on at its boundary with the core; layout staged in .cache/mypy-addon)" >&2
  mypy_addon || { local r=$?; [ "$mypy_rc" != 0 ] || mypy_rc=$r; }
  if [ "$mypy_rc" = 1 ] && [ "$MYPY_GATES" != 1 ]; then
    echo "note: mypy's findings above are a report, not a failure, until MYPY_GATES=1 in dev.sh" >&2
  elif [ "$mypy_rc" != 0 ]; then rc=1; fi
  if [ "$rc" != 0 ]; then echo "error: lint failed (see above)" >&2; fi
  return "$rc"
}

# mypy_addon: mypy over the add-on as Blender imports it (kasumi/addon beside kasumi/core, as addon/devload.py
# stages it), so its relative imports of the core resolve; addon/extension_init.py is kasumi/__init__.py there.
mypy_addon() {
  local stage=.cache/mypy-addon/kasumi
  mkdir -p "$stage"
  ln -sfn ../../../addon "$stage/addon"; ln -sfn ../../../core "$stage/core"
  ln -sfn ../../../addon/extension_init.py "$stage/__init__.py"
  MYPYPATH=.cache/mypy-addon .venv-lint/bin/mypy --python-executable .venv/bin/python -p kasumi.addon \
    --exclude 'extension_init\.py$'
}

# pytest_in VENV ARGS: pytest in that venv, on JOBS xdist workers unless ARGS choose (-n / -p no:xdist).
pytest_in() {
  local venv=$1; shift
  local xdist=(-n "$JOBS" --dist loadfile)
  case " $* " in *" -n "*|*" -n="*|*" --numprocesses"*|*"no:xdist"*) xdist=() ;; esac
  [ "$JOBS" = 0 ] && xdist=()
  "$venv/bin/python" -m pytest -p no:cacheprovider "${xdist[@]}" "$@"
}

# venvs_for_blender_file FILE: the venvs a tests/blender file drives besides .venv (the 3.11 run's own).
venvs_for_blender_file() {
  local f=$1
  [ -f "$f" ] || { echo ".venv-bpy42 .venv-bpy50 .venv-bpy53 .venv-clean311 .venv-clean313"; return; }
  if grep -q "INTERPRETERS\|BPY42\|BPY50\|BPY53" "$f"; then echo ".venv-bpy42 .venv-bpy50 .venv-bpy53"; fi
  if grep -q "KASUMI_CLEAN" "$f"; then echo ".venv-bpy53 .venv-clean311 .venv-clean313"; fi
}

# The runs. Each numpy line runs the core suite (tests/ outside tests/blender, and core's doctests) once:
# every core module runs on numpy, and numpy 1.26 and 2 differ (dtypes, promotion, printing). The
# Blender-side suite (tests/blender) runs once, from the 3.11 run: each of its tests starts the bpy
# interpreter it is about ($KASUMI_BPY42/50/53_PYTHON, the clean rooms) itself, so running it from the
# 3.13 line too would repeat the same subprocesses. The Blender-rendered sky fixtures are rendered
# once, by .venv's bpy ($KASUMI_SKY_PYTHON), into the content-hashed cache both lines read.
run_tests() {
  local quick=0 arg f rel core=() blender=() blender_venvs=() opts=() venvs rc1=0 rc2=0 both=1
  for arg in "$@"; do
    f=${arg%%::*}
    if [ "$arg" = --quick ]; then quick=1
    elif [ -e "$f" ] && [[ "$arg" != -* ]]; then
      rel=${f#"$ROOT"/}; rel=${rel#./}; rel=${rel%/}; [ "$rel" != "$ROOT" ] || rel=.
      case "$rel/" in
        tests/blender/*) blender+=("$arg") ;;
        ./|tests/) core+=("$arg"); blender_venvs+=(tests/blender) ;;  # a folder that holds both (pytest
          # collects tests/blender from it; naming tests/blender again would make pytest 8 collect only that)
        *) core+=("$arg") ;;
      esac
    else opts+=("$arg"); fi
  done
  if [ "$quick" = 1 ]; then
    setup; export_interpreters
    echo "== quick: the core suite on Python 3.11 / numpy 1.26 (.venv), no Blender-side or slow tests" >&2
    pytest_in .venv --ignore=tests/blender -m "not slow and not blender" "${opts[@]}" "${core[@]}"
    return
  fi
  if [ ${#core[@]} = 0 ] && [ ${#blender[@]} = 0 ]; then  # everything: pyproject's testpaths
    setup_all; export_interpreters
    lint || exit 1
  else
    [ ${#core[@]} != 0 ] || both=0
    # one file: its tests in one worker anyway (--dist loadfile), so no workers to start
    [ $(( ${#core[@]} + ${#blender[@]} )) != 1 ] || [ -n "${KASUMI_JOBS:-}" ] || JOBS=0
    venvs=".venv"
    [ ${#core[@]} = 0 ] || venvs+=" .venv-bpy53"
    for f in "${blender[@]}" "${blender_venvs[@]}"; do venvs+=" $(venvs_for_blender_file "${f%%::*}")"; done
    for f in $(echo "$venvs" | tr ' ' '\n' | sort -u); do WANT=$f setup_one; done
    export_interpreters
  fi
  if [ "$both" = 1 ]; then
    echo "== core suite on Python 3.13 / numpy 2 (.venv-bpy53): ${core[*]:-tests core}" >&2
    # single_line: tests whose subject does not change with the Python/numpy line (the skip policy's throw-away
    # suites, the farm bundle's templates): the 3.11 run below has them
    pytest_in .venv-bpy53 --ignore=tests/blender -m "not single_line" "${opts[@]}" "${core[@]}" || rc1=$?
  fi
  echo "== Python 3.11 / numpy 1.26 (.venv, bpy 4.5; Blender 4.2, 5.0, 5.3 and clean rooms as subprocesses):" \
       "${core[*]:-} ${blender[*]:-}" >&2
  pytest_in .venv "${opts[@]}" "${core[@]}" "${blender[@]}" || rc2=$?
  if [ "$rc1" != 0 ] || [ "$rc2" != 0 ]; then
    echo "error: tests failed (numpy 2 line: exit $rc1, numpy 1.26 line: exit $rc2)" >&2
    [ "$rc2" != 0 ] && exit "$rc2"; exit "$rc1"
  fi
}

cmd=${1:-help}; shift || true
case "$cmd" in
  setup) setup_all; echo "ready: .venv (bpy 4.5), .venv-bpy42, .venv-bpy50, .venv-bpy53, .venv-clean311, .venv-clean313, .venv-lint" ;;
  demo)  setup; exec .venv/bin/python sample_scenes/main_job.py "$@" ;;
  test)  run_tests "$@" ;;
  lint)  lint ;;
  mypy-addon) mypy_addon ;;  # lint's add-on half alone (the pre-commit hook)
  build) setup; WANT=.venv-bpy53 setup_one; export_interpreters; exec .venv/bin/python tools/build_extension.py "$@" ;;
  bench) setup; exec .venv/bin/python -m benchmarks "$@" ;;
  kasumi) setup; exec .venv/bin/kasumi "$@" ;;
  *) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; [ "$cmd" = help ] || exit 2 ;;
esac
