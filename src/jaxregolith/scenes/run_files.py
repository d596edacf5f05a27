"""A finished lab-test run on disk: one ``.npz`` per run (its arrays, and its scalars as JSON),
written under a temporary name and renamed, so that a test run again (or a task on another
worker) finds only whole runs. Used by the direct shear and penetration tests."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

__all__ = ["save_run", "load_run"]


def save_run(path: Path, run) -> None:
    """Write the dataclass ``run`` (NumPy arrays and JSON scalars; None fields left out)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields = vars(run)
    arrays = {k: v for k, v in fields.items() if isinstance(v, np.ndarray)}
    meta = {k: v for k, v in fields.items() if not isinstance(v, np.ndarray) and v is not None}
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def load_run(path: Path, cls):
    """The ``cls`` run written by :func:`save_run` at ``path``."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        return cls(**arrays, **json.loads(str(z["meta"])))
