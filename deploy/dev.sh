#!/usr/bin/env bash
# Bootstraps a virtual environment in .venv (once per pyproject.toml change) and runs
#   deploy/dev.sh demo [ARGS]   the embedded demo (reconfleet demo)
#   deploy/dev.sh test [ARGS]   ruff, mypy and the test suite
#   deploy/dev.sh faces [--check]  rewrite the subpackages' public faces (deploy/faces.py)
#   deploy/dev.sh ARGS...       any reconfleet subcommand
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
py="${PYTHON:-python3}"
stamp="$venv/.installed-$(sha256sum "$root/pyproject.toml" | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "reconfleet: setting up $venv (first run only)..." >&2
  "$py" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11 or newer is needed")'
  [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -e "$root[dev]"
  rm -f "$venv"/.installed-* && touch "$stamp"
fi
cmd="${1:-demo}"
[ $# -gt 0 ] && shift
case "$cmd" in
  demo) exec "$venv/bin/reconfleet" demo "$@" ;;
  test)
    cd "$root"
    "$venv/bin/ruff" check planner fleet daemon tests bench deploy
    "$venv/bin/mypy"
    "$venv/bin/mypy" --strict deploy/faces.py
    # flights and daemon runs mostly wait on real time: test files run in parallel workers
    # (one file per worker at a time, so a file's fixtures and PX4 instances stay its own;
    # tests/conftest.py: the files whose tests are independent flights are spread by test)
    # bytecode caches on even where the environment turns them off: otherwise every worker
    # (pytest's assertion rewriting of ~150 test modules) and every daemon or CLI child they
    # start compiles its modules from source again (collection 9.5 s CPU per worker, 4.1 s)
    unset PYTHONDONTWRITEBYTECODE
    workers=${RECONFLEET_TEST_WORKERS:-5}
    if [ -n "${PX4_BUILD_DIR:-}" ] && [ $# -eq 0 ]; then
        # with PX4: the PX4 SIH scenarios after the rest, two files at a time, so that real
        # PX4 is not starved by five CPU-bound workers (a false mode report and a simulated
        # landing late under that load failed a clean-clone run, 2026-12-24)
        rc=0
        "$venv/bin/pytest" -n "$workers" --dist loadgroup -m "not px4" || rc=$?
        "$venv/bin/pytest" -n 2 --dist loadgroup -m px4 -p no:randomly || rc=$((rc ? rc : $?))
        exit "$rc"
    fi
    exec "$venv/bin/pytest" -n "$workers" --dist loadgroup "$@"
    ;;
  faces) exec "$venv/bin/python" "$root/deploy/faces.py" "$root" "$@" ;;
  *) exec "$venv/bin/reconfleet" "$cmd" "$@" ;;
esac
