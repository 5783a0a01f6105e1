"""Small helpers for the files the tools read and write: a shipped scenario file by name,
and summaries as strict JSON. Imports nothing of gcs_tools, so every tool can use it."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np


def shipped(name: str) -> str:
    """The path of a file shipped in sim/scenarios (``demo.toml``, ``demo.plan``, ...)."""
    return str(resources.files("sim.scenarios").joinpath(name))


def json_safe(obj):
    """``obj`` with every NaN and inf made None (null), in dicts, lists and tuples."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def write_json(path: str | Path, obj) -> None:
    """``obj`` as strict JSON (json_safe), indented, at ``path``."""
    Path(path).write_text(json.dumps(json_safe(obj), indent=2))
