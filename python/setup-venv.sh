#!/usr/bin/env bash
# Makes (or refreshes) the Python environment of npd_rt under target/, with
# python/requirements.txt installed, and prints the path of its python3.
# Called by the tests that run a Python controller, so a fresh clone needs
# nothing installed by hand. Override the location with NPD_PYTHON_VENV.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${NPD_PYTHON_VENV:-$root/target/npd-py}"
req="$root/python/requirements.txt"
stamp="$venv/.requirements"
mkdir -p "$(dirname "$venv")"
# Tests run in parallel: one installs, the others wait for it.
exec 9>"$venv.lock"
flock 9
if [ ! -x "$venv/bin/python3" ]; then
    python3 -m venv "$venv" >&2
fi
if ! cmp -s "$req" "$stamp"; then
    "$venv/bin/python3" -m pip install --quiet --disable-pip-version-check -r "$req" >&2
    cp "$req" "$stamp"
fi
echo "$venv/bin/python3"
