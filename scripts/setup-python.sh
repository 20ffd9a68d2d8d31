#!/usr/bin/env bash
# A Python environment in .venv/ (git-ignored) with the tools our users open our
# outputs with, so the tests can check interoperability: `mujoco` (the same 3.17.0),
# `pyarrow` and `pandas` (what LeRobot reads datasets with), and `rerun-sdk` at the
# version of our `rerun` crate (its `rerun rrd verify` checks our recordings), and
# `openpi-client` with `websockets` and `msgpack` (the reference client of the remote-policy
# protocol, `haptic-twin serve`). openpi-client 0.1.2 declares numpy<2, which mujoco 3.17
# and pyarrow 23 rule out; the two modules we use (msgpack_numpy, websocket_client_policy)
# only call numpy's long-stable ndarray/dtype API, so it goes in without its declared
# dependencies, which are listed here instead (dm-tree is only for its action-chunk broker).
# `gymnasium` and `pytest` run the Python package's tests (gym/tests/gym.rs loads the
# extension cargo builds; gymnasium 1.2 is inside LeRobot 0.4.4's >=1.1.1,<2), and
# `maturin` builds the package for scripts/setup-gym and wheels (with `patchelf`, which
# it needs to bundle libmujoco into a wheel).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
want="mujoco==3.17.0 pyarrow==23.0.1 pandas==2.3.3 rerun-sdk==0.36.3 msgpack==1.2.4 websockets==17.4 gymnasium==1.2.3 pytest==8.4.2 maturin==1.16.0 patchelf==0.17.2.4"
nodeps="openpi-client==0.1.2"
stamp="$venv/.haptic-twin-$(echo "$want $nodeps" | tr ' =' '_-')"
[ -f "$stamp" ] && exit 0
if ! python3 -m venv --help >/dev/null 2>&1; then
  echo "haptic-twin setup: python3 with venv is needed for the interop checks (apt-get install python3-venv)" >&2
  exit 1
fi
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
echo "haptic-twin setup: installing $want into .venv" >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check $want \
  || { echo "haptic-twin setup: could not install $want from PyPI" >&2; exit 1; }
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps $nodeps \
  || { echo "haptic-twin setup: could not install $nodeps from PyPI" >&2; exit 1; }
touch "$stamp"
