#!/usr/bin/env bash
# One entry point for a fresh clone: creates (or reuses) .venv, installs the locked versions, runs.
#   ./dev.sh main   -> the project's main job: haptic-gym leaderboard on its default suite
#   ./dev.sh test   -> the test suite
#   ./dev.sh lock   -> regenerate requirements/lock.txt (and haptic_gym/_lock.json) from
#                      pyproject.toml's dev extra; extra arguments go to pip-compile
#                      (e.g. ./dev.sh lock --upgrade, ./dev.sh lock -P numpy)
#   ./dev.sh goldens -> regenerate tests/goldens/*.json (after a change meant to move the numbers)
#   ./dev.sh docs   -> the docs site with the API reference, built strictly into site/ (mkdocs.yml;
#                      a warning fails it); extra arguments go to mkdocs build
#   ./dev.sh <any haptic-gym arguments>
# The venv holds exactly requirements/lock.txt (pip install -r, hash-checked) plus the project
# itself (pip install --no-deps -e .); it is reinstalled when the lock or pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")"
VENV=.venv
LOCK=requirements/lock.txt
PY=${PYTHON:-python3}

if [[ ${1:-} == lock ]]; then
    shift
    TOOLS=.venv-tools  # pip-tools lives apart so it never enters the locked environment
    if [[ ! -x $TOOLS/bin/pip-compile ]]; then
        echo "[dev.sh] creating $TOOLS with pip-tools" >&2
        "$PY" -m venv "$TOOLS"
        $TOOLS/bin/python -m pip install -q "pip-tools==7.6.2"
    fi
    echo "[dev.sh] compiling $LOCK (a few minutes: every file's hash is collected)" >&2
    # The index and find-links options stay out of the file: they are this machine's (pip.conf).
    CUSTOM_COMPILE_COMMAND="./dev.sh lock" $TOOLS/bin/pip-compile -q \
        --extra dev --strip-extras --allow-unsafe --generate-hashes \
        --no-emit-index-url --no-emit-find-links \
        --constraint requirements/pins.in --output-file "$LOCK" "$@" pyproject.toml
    # The pins an installed haptic_gym compares itself against (haptic_gym.provenance).
    $TOOLS/bin/python haptic_gym/provenance.py write-lock-json "$LOCK" haptic_gym/_lock.json
    exit 0
fi

stamp_src=$(cat pyproject.toml "$LOCK" | sha256sum | cut -c1-16)
if [[ ! -x $VENV/bin/python ]]; then
    echo "[dev.sh] creating $VENV" >&2
    "$PY" -m venv "$VENV"
fi
if [[ ! -f $VENV/.stamp || $(cat $VENV/.stamp) != "$stamp_src" ]]; then
    echo "[dev.sh] installing $LOCK and haptic-gym into $VENV (about a minute)" >&2
    $VENV/bin/python -m pip install -q --upgrade pip >/dev/null
    $VENV/bin/python -m pip install -q -r "$LOCK"
    $VENV/bin/python -m pip install -q --no-deps -e .
    echo "$stamp_src" > $VENV/.stamp
fi
export MUJOCO_GL=${MUJOCO_GL:-egl}
cmd=${1:-main}
case "$cmd" in
    main) shift || true; exec $VENV/bin/haptic-gym leaderboard "$@" ;;
    test) shift; exec $VENV/bin/python -m pytest "$@" ;;
    goldens) shift; exec $VENV/bin/python tests/golden_cases.py --write ;;
    docs) shift; exec $VENV/bin/mkdocs build --strict "$@" ;;
    *) exec $VENV/bin/haptic-gym "$@" ;;
esac
