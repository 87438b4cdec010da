# SPDX-License-Identifier: Apache-2.0
"""Import a script that is not part of a package (``benchmarks/*.py``, ``scenes/generate.py``, ...) as a module."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script(path: str | Path, name: str | None = None):
    """The module executed from ``path`` (relative paths from the repository root), named ``name`` or its stem."""
    path = Path(path)
    if not path.is_absolute():
        path = ROOT / path
    spec = importlib.util.spec_from_file_location(name or path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
