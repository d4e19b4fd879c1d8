"""What a run records about where it ran: package versions, git commit, machine; and the
atomic writers its records use (``run.json`` of training, dataset metadata, CSV tables)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import platform
import subprocess
from collections.abc import Iterable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

#: The packages whose versions a training run records.
TRAINING_PACKAGES = ("scvx-parking", "stable-baselines3", "sb3-contrib", "torch", "gymnasium",
                     "highway-env", "numpy", "minari")


def package_versions(names: Iterable[str] = TRAINING_PACKAGES) -> dict[str, str | None]:
    """Versions of Python and of the packages ``names`` (``None``: not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_commit() -> dict[str, Any] | None:
    """The repository's HEAD commit and whether the tree has changes, if it is a git tree."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head, "dirty": dirty}


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex): which model a report evaluated, whatever its
    path. For a folder (an ensemble of models), of its files' relative names and bytes in
    sorted order."""
    p = Path(path)
    digest = hashlib.sha256()
    folder = p.is_dir()
    files = sorted(x for x in p.rglob("*") if x.is_file()) if folder else [p]
    for file in files:
        if folder:
            digest.update(file.relative_to(p).as_posix().encode() + b"\0")
        with file.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def machine_info() -> dict[str, Any]:
    """CPU count, torch threads and platform (where the wall time was measured)."""
    import torch

    return {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "platform": platform.platform(), "processor": platform.processor() or None}


def run_record_path(path: str | Path) -> Path:
    """Where the ``run.json`` of a model zip at ``path`` is: beside it, or in the run
    folder ``path``."""
    p = Path(path)
    return (p if p.is_dir() else p.parent) / "run.json"


def read_run_record(path: str | Path) -> dict[str, Any]:
    """The ``run.json`` of the model zip or run folder at ``path`` ({} when there is none
    or it cannot be read)."""
    run = run_record_path(path)
    try:
        record = json.loads(run.read_text()) if run.is_file() else {}
    except (OSError, json.JSONDecodeError):
        return {}
    return record if isinstance(record, dict) else {}


def csv_text(rows: Iterable[Sequence[Any]]) -> str:
    """``rows`` as CSV text (the csv module's dialect: quoted as needed, CRLF ends)."""
    buffer = io.StringIO()
    csv.writer(buffer).writerows(rows)
    return buffer.getvalue()


def write_text_atomic(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` all at once (a temporary file, fsync, rename)."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON (NaN and inf as null), atomically."""
    write_text_atomic(path, json.dumps(_json_safe(data), indent=2) + "\n")


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value
