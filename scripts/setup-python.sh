#!/usr/bin/env bash
# A Python environment in .venv/ (git-ignored) with the tools our users open our
# outputs with, so the tests can check interoperability: `mujoco` (the same 3.17.0),
# `pyarrow` and `pandas` (what LeRobot reads datasets with), and `rerun-sdk` at the
# version of our `rerun` crate (its `rerun rrd verify` checks our recordings).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
want="mujoco==3.17.0 pyarrow==23.0.1 pandas==2.3.3 rerun-sdk==0.36.3"
stamp="$venv/.haptic-twin-$(echo "$want" | tr ' =' '_-')"
[ -f "$stamp" ] && exit 0
if ! python3 -m venv --help >/dev/null 2>&1; then
  echo "haptic-twin setup: python3 with venv is needed for the interop checks (apt-get install python3-venv)" >&2
  exit 1
fi
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
echo "haptic-twin setup: installing $want into .venv" >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check $want \
  || { echo "haptic-twin setup: could not install $want from PyPI" >&2; exit 1; }
touch "$stamp"
