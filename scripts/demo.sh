#!/usr/bin/env bash
# The main job on shipped defaults: simulate a short match into out/ (recording, USD, preview PNG), then
# the Blender add-on's run (under the bpy wheel, the built extension installed as a user would):
# simulate through its operators, bake onto the built-in character, paddles and ball, render a frame
# and save out/blender/match.blend. Extra arguments go to the simulation demo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" --bpy311
cd "$root"
.venv/bin/python -m sim_backend demo --out out "$@"
exec .venv-bpy311/bin/python tools/blender_demo.py out/blender
