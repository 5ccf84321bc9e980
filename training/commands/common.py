"""What the commands share: `--set KEY=VALUE` settings on a config, and tasks run side by side in forked
processes (the run's provenance is training/provenance.py)."""

from __future__ import annotations

import json


def apply_overrides(pairs: list[str], config):
    """`key=value` settings on top of a config dataclass, `env.key=value` for a nested one; values parsed as JSON."""
    from dataclasses import fields, is_dataclass, replace

    nested: dict[str, list[str]] = {}
    changes = {}
    names = {f.name: f for f in fields(config)}
    for pair in pairs:
        key, _, value = pair.partition("=")
        head, dot, rest = key.partition(".")
        if head not in names or (dot and not is_dataclass(getattr(config, head))):
            raise SystemExit(f"error: --set {key}: unknown setting; known: {', '.join(sorted(names))}")
        if dot:
            nested.setdefault(head, []).append(f"{rest}={value}")
            continue
        parsed = json.loads(value)
        changes[key] = tuple(parsed) if isinstance(parsed, list) else parsed
    for head, sub in nested.items():
        changes[head] = apply_overrides(sub, getattr(config, head))
    return replace(config, **changes)


def in_processes(task, n: int, jobs: int) -> list:
    """[task(0), ..., task(n - 1)], run in up to `jobs` forked processes (each inherits what `task`
    closes over, so nothing but the index and the result is pickled); in this process when `jobs` is 1."""
    if jobs <= 1 or n <= 1:
        return [task(i) for i in range(n)]
    import multiprocessing

    global _TASK
    _TASK = task
    try:
        with multiprocessing.get_context("fork").Pool(min(jobs, n)) as pool:
            return pool.map(_run_task, range(n), chunksize=1)
    finally:
        _TASK = None


_TASK = None


def _run_task(i: int):
    return _TASK(i)
