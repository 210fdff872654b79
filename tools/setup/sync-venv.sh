#!/usr/bin/env bash
# Make .venv exactly what tools/setup/requirements.lock says (make setup), then install the project
# into it editable. Fresh machine: python3 -m venv brings only pip; pip installs the locked uv
# (hash-checked), and uv syncs every other package to the lock, removing what the lock does not list.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
venv=${1:?usage: sync-venv.sh VENV [PYTHON]}
python=${2:-python3}
lock="$here/requirements.lock"
test -x "$venv/bin/python" || "$python" -m venv "$venv"
if ! "$venv/bin/uv" --version >/dev/null 2>&1 || [[ "$("$venv/bin/uv" --version | cut -d' ' -f2)" != "$(sed -n 's/^uv==\([^ ]*\).*/\1/p' "$lock")" ]]; then
  req=$(mktemp); trap 'rm -f "$req"' EXIT
  "$venv/bin/python" "$here/lock.py" bootstrap "$req"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --require-hashes --no-deps -r "$req"
fi
export UV_LINK_MODE=copy   # the uv cache may be on another file system than the work tree
"$venv/bin/uv" pip sync -q --python "$venv/bin/python" --require-hashes "$lock"
# the core's bindings are left to make build here (setup.py, ALLEGRO_CORE_PY=skip)
ALLEGRO_CORE_PY=skip "$venv/bin/uv" pip install -q --python "$venv/bin/python" --no-deps --no-build-isolation -e "$repo"
# the former home of the LCM types (build/lcm/python); they are the package allegro_lcm now
rm -f "$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/allegro_lcm_generated.pth"
"$venv/bin/python" "$here/lock.py" check
