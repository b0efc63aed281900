#!/usr/bin/env bash
# One entry point for a fresh clone: creates (or reuses) .venv, installs the project, then runs.
#   ./dev.sh main   -> the project's main job: haptic-gym leaderboard on its default suite
#   ./dev.sh test   -> the test suite
#   ./dev.sh <any haptic-gym arguments>
set -euo pipefail
cd "$(dirname "$0")"
VENV=.venv
PY=${PYTHON:-python3}
stamp_src=$(cat pyproject.toml | sha256sum | cut -c1-16)
if [[ ! -x $VENV/bin/python ]]; then
    echo "[dev.sh] creating $VENV" >&2
    "$PY" -m venv "$VENV"
fi
if [[ ! -f $VENV/.stamp || $(cat $VENV/.stamp) != "$stamp_src" ]]; then
    echo "[dev.sh] installing haptic-gym and its test tools into $VENV (about a minute)" >&2
    $VENV/bin/python -m pip install -q --upgrade pip >/dev/null
    # torch first, pinned: this machine keeps a CPU build of 2.13.0 on disk.
    $VENV/bin/python -m pip install -q "torch==2.13.0"
    $VENV/bin/python -m pip install -q -e ".[dev]"
    echo "$stamp_src" > $VENV/.stamp
fi
export MUJOCO_GL=${MUJOCO_GL:-egl}
cmd=${1:-main}
case "$cmd" in
    main) shift || true; exec $VENV/bin/haptic-gym leaderboard "$@" ;;
    test) shift; exec $VENV/bin/python -m pytest "$@" ;;
    *) exec $VENV/bin/haptic-gym "$@" ;;
esac
