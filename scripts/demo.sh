#!/usr/bin/env bash
# The main job on shipped defaults: simulate a short match into out/ (recording, USD, preview PNG).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
exec .venv/bin/python -m sim_backend demo --out out "$@"
