# Sourced by tools/test, tools/sitl and tools/hil: make sure the project's virtual environment
# exists and has the project installed, creating or refreshing it when pyproject.toml changed.
# Needs only Python 3.11+ with pip and venv on the machine.

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${OTHEX_VENV:-$ROOT/.venv}

find_python() {
  for py in python3.11 python3.12 python3.13 python3; do
    if command -v "$py" >/dev/null 2>&1 &&
      "$py" -c 'import sys; sys.exit(0 if (3, 11) <= sys.version_info[:2] < (3, 14) else 1)'; then
      echo "$py"
      return 0
    fi
  done
  echo "tools: Python 3.11 to 3.13 is required and was not found on PATH" >&2
  return 1
}

ensure_venv() {
  local stamp="$VENV/.installed" want
  want=$(cat "$ROOT/pyproject.toml" | sha256sum | cut -d' ' -f1)
  if [ ! -x "$VENV/bin/python" ]; then
    local py
    py=$(find_python) || return 1
    echo "tools: creating the virtual environment in $VENV" >&2
    "$py" -m venv "$VENV" || return 1
  fi
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "tools: installing the project and its dependencies into $VENV" >&2
    "$VENV/bin/python" -m pip install --quiet --upgrade pip >&2 || return 1
    "$VENV/bin/python" -m pip install --quiet -e "$ROOT[test,cluster]" >&2 || return 1
    echo "$want" >"$stamp"
  fi
}
