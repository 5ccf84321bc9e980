"""The whole-body controller: task-space inverse dynamics over physically feasible strokes, with
footsteps and a balance plan (docs/wbc.md)."""
