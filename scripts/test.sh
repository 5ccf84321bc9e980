#!/usr/bin/env bash
# The whole test suite: sets up .venv and the three bpy environments when missing, runs pytest on the
# project under .venv, then the add-on tests (tests/addon: build the extension, install it with
# Blender's own tooling) under bpy 4.2 LTS and 5.0 / Python 3.11 and bpy 5.3 / Python 3.13.
# Extra arguments go to every pytest run. Ends with one line adding up all four runs.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" --bpy
cd "$root"
reports="$root/dist/test-reports"
rm -rf "$reports"
mkdir -p "$reports"
status=0
echo "== sim_backend and tools (.venv, $(.venv/bin/python --version))"
.venv/bin/python -m pytest --junitxml="$reports/main.xml" "$@" || status=$?
for env in .venv-bpy42 .venv-bpy311 .venv-bpy313; do
  echo "== add-on under $env ($("$env/bin/python" --version))"
  "$env/bin/python" -m pytest tests/addon --junitxml="$reports/$env.xml" "$@" || status=$?
done
.venv/bin/python - "$reports" <<'PY'
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

totals = dict(tests=0, failures=0, errors=0, skipped=0)
for report in sorted(Path(sys.argv[1]).glob("*.xml")):
    for suite in ET.parse(report).getroot().iter("testsuite"):
        for key in totals:
            totals[key] += int(suite.get(key, 0))
failed = totals["failures"] + totals["errors"]
passed = totals["tests"] - failed - totals["skipped"]
line = f"{passed} passed, {failed} failed"
print(f"total: {line}" + (f", {totals['skipped']} skipped" if totals["skipped"] else ""))
PY
exit "$status"
