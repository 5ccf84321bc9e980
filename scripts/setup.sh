#!/usr/bin/env bash
# Creates .venv at the repo root when missing and installs the project with its test extras.
# With --bpy (or --bpy42 / --bpy311 / --bpy313) also the Blender environments the add-on is tested under:
# .venv-bpy42 (Python 3.11 + bpy 4.2.x LTS), .venv-bpy311 (Python 3.11 + bpy 5.0.x) and
# .venv-bpy313 (Python 3.13 + bpy 5.3.x).
# Re-running is cheap: each install is skipped while what it installs is unchanged.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "creating .venv with $($python --version)"
  "$python" -m venv .venv
fi
stamp=.venv/.installed-$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ]; then
  log=.venv/install.log
  echo "installing the project and its test dependencies into .venv (log: $log)"
  if ! { .venv/bin/python -m pip install --upgrade pip && .venv/bin/python -m pip install -e ".[test]"; } >"$log" 2>&1; then
    tail -n 30 "$log"
    echo "install failed; see $log" >&2
    exit 1
  fi
  rm -f .venv/.installed-*
  touch "$stamp"
fi

BPY42_SPEC="bpy==4.2.23 numpy<2"  # the 4.2 wheel does not pin numpy; it is built against numpy 1
BPY311_SPEC="bpy==5.0.1"
BPY313_SPEC="bpy==5.3.0"

find_python() {  # find_python 3.13 -> path of a working python3.13 (from pyenv, or on PATH)
  local want="$1" candidate version candidates=()
  if command -v pyenv >/dev/null 2>&1; then
    version="$(pyenv versions --bare 2>/dev/null | grep -E "^${want//./\\.}(\.[0-9]+)?$" | tail -n 1 || true)"
    [ -n "$version" ] && candidates+=("$(pyenv root)/versions/$version/bin/python$want")
  fi
  command -v "python$want" >/dev/null 2>&1 && candidates+=("$(command -v "python$want")")
  for candidate in "${candidates[@]}"; do
    # pyenv's shims exist for every version but run only the selected ones: check it runs.
    if "$candidate" -c "import sys; assert sys.version_info[:2] == tuple(map(int, '$want'.split('.')))" 2>/dev/null; then
      echo "$candidate"
      return
    fi
  done
  echo "Python $want not found (in pyenv, or on PATH as python$want): needed for the add-on tests" >&2
  return 1
}

bpy_venv() {  # bpy_venv DIR PYTHON_VERSION BPY_SPEC
  local dir="$1" py="$2" spec="$3"
  local stamp="$dir/.installed-$(echo "$spec pytest numpy" | sha256sum | cut -c1-16)"
  [ -f "$stamp" ] && return
  if [ ! -x "$dir/bin/python" ]; then
    local interpreter
    interpreter="$(find_python "$py")"
    echo "creating $dir with $("$interpreter" --version)"
    "$interpreter" -m venv "$dir"
  fi
  echo "installing $spec and pytest into $dir (log: $dir/install.log)"
  # shellcheck disable=SC2086  # a spec may name several requirements
  if ! "$dir/bin/python" -m pip install $spec "pytest>=8" >"$dir/install.log" 2>&1; then
    tail -n 30 "$dir/install.log"
    echo "install failed; see $dir/install.log" >&2
    exit 1
  fi
  rm -f "$dir"/.installed-*
  touch "$stamp"
}

for arg in "$@"; do
  case "$arg" in
    --bpy)
      bpy_venv .venv-bpy42 3.11 "$BPY42_SPEC"
      bpy_venv .venv-bpy311 3.11 "$BPY311_SPEC"
      bpy_venv .venv-bpy313 3.13 "$BPY313_SPEC"
      ;;
    --bpy42) bpy_venv .venv-bpy42 3.11 "$BPY42_SPEC" ;;
    --bpy311) bpy_venv .venv-bpy311 3.11 "$BPY311_SPEC" ;;
    --bpy313) bpy_venv .venv-bpy313 3.13 "$BPY313_SPEC" ;;
    *) echo "setup.sh: unknown option $arg (known: --bpy, --bpy42, --bpy311, --bpy313)" >&2; exit 2 ;;
  esac
done
