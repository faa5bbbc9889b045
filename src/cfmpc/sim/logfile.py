"""A run log's files: ``log.npz`` (every array and the meta as JSON) plus ``meta.json`` in the
run's output directory, and the chunks written while it runs.

Written as the run goes (:func:`start_log`, ``LogRecorder(chunk_dir=...)``): ``meta.json``
(outcome "running") when the run starts, then every ``chunk_ticks`` ticks one file
``log.chunks/chunk-NNNNN.npz`` (written to a temporary name and renamed, so a file there is
always whole). The final ``log.npz`` replaces the chunks when the run ends (:func:`save_log`).
A run killed outright (SIGKILL, power loss) leaves the chunks: :func:`load_log` then assembles
every whole chunk, all but the last ``chunk_ticks`` ticks at most, as a log with outcome
"truncated". The arrays and the meta: :mod:`cfmpc.sim.log`.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cfmpc.sim.log import (
    ARRAY_FIELDS,
    CHUNK_GLOB,
    FORMAT,
    TICK_FIELDS,
    LogError,
    RunLog,
    json_safe,
)

__all__ = [
    "LOG_FILE",
    "META_FILE",
    "CHUNK_DIR",
    "check_out_dir",
    "start_log",
    "save_log",
    "load_log",
]

#: File names inside a run's output directory.
LOG_FILE = "log.npz"
META_FILE = "meta.json"
#: Folder of the chunks a running log is written in (removed once ``log.npz`` is saved).
CHUNK_DIR = "log.chunks"

Array = NDArray[Any]

def _meta_text(meta: Mapping[str, Any]) -> str:
    """``meta.json``'s text (without its last newline): JSON of the meta with the format tag."""
    return json.dumps(json_safe(dict(meta, format=FORMAT)), indent=2, sort_keys=True,
                      allow_nan=False)


def _write_meta(out: Path, text: str) -> None:
    tmp_meta = out / (META_FILE + ".tmp")
    tmp_meta.write_text(text + "\n")
    os.replace(tmp_meta, out / META_FILE)


def check_out_dir(folder: str | Path, flag: str = "--out") -> Path:
    """Create ``folder`` (with its parents) and check that a file can be written in it;
    :class:`LogError` naming ``flag`` and the folder otherwise (before any run starts)."""
    import tempfile

    p = Path(folder)
    try:
        if p.exists() and not p.is_dir():
            raise NotADirectoryError(20, "exists and is not a folder")
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".cfmpc-write-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise LogError(f"{flag} {p}: cannot write there: {exc.strerror or exc}") from None
    return p


def start_log(out_dir: str | Path, meta: Mapping[str, Any]) -> Path:
    """Prepare ``out_dir`` for a log written as the run goes: remove an older log there, write
    ``meta.json`` (outcome "running") and create the chunk folder, whose path is returned.
    Raises :class:`LogError` (naming the folder) when it cannot be written."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / LOG_FILE).unlink(missing_ok=True)
        chunks = out / CHUNK_DIR
        shutil.rmtree(chunks, ignore_errors=True)
        chunks.mkdir()
        _write_meta(out, _meta_text(dict(meta, outcome="running", reason=None)))
    except OSError as exc:
        raise LogError(f"{out}: cannot write the run log there: {exc}") from None
    return chunks


def save_log(log: RunLog, out_dir: str | Path) -> Path:
    """Write ``out_dir/log.npz`` (arrays + embedded meta) and ``out_dir/meta.json``, then
    remove the chunks of :func:`start_log`.

    Both are written to a temporary name first and renamed, so a crash never leaves a
    half-written log. Returns the ``.npz`` path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta_text = _meta_text(log.meta)
    payload = log.arrays()
    payload["meta_json"] = np.array(meta_text)
    npz = out / LOG_FILE
    tmp = out / (LOG_FILE + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **payload)
    os.replace(tmp, npz)
    _write_meta(out, meta_text)
    shutil.rmtree(out / CHUNK_DIR, ignore_errors=True)
    return npz


def _load_chunks(folder: Path) -> RunLog:
    """The log of a run that never saved ``log.npz``: its whole chunks, outcome "truncated"."""
    where = folder / CHUNK_DIR
    try:
        meta = json.loads((folder / META_FILE).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise LogError(f"{folder / META_FILE}: cannot read the meta of a truncated log: "
                       f"{exc}") from None
    if meta.get("format") != FORMAT:
        raise LogError(f"{folder / META_FILE}: format: expected {FORMAT!r}, got "
                       f"{meta.get('format')!r}")
    parts: list[dict[str, Array]] = []
    for f in sorted(where.glob(CHUNK_GLOB)):
        try:
            with np.load(f, allow_pickle=False) as z:
                parts.append({k: z[k] for k in z.files})
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            break  # a damaged chunk ends what can be trusted
    if not parts:
        raise LogError(f"{where}: the run was stopped before its first chunk was written "
                       "(no ticks to read)")
    keys: dict[str, None] = {}
    for part in parts:
        keys.update(dict.fromkeys(part))
    data: dict[str, Array] = {}
    for k in keys:
        ref = next(part[k] for part in parts if k in part)
        pieces = []
        for part in parts:
            n = part["t"].shape[0]
            if k in part and part[k].shape[1:] == ref.shape[1:]:
                pieces.append(part[k])
            else:
                pieces.append(np.full((n, *ref.shape[1:]), np.nan))
        data[k] = np.concatenate(pieces)
    missing = [name for name in TICK_FIELDS if name not in data]
    if missing:
        raise LogError(f"{where}: chunks lack arrays {missing}")
    n = int(data["t"].shape[0])
    period = float(meta.get("period") or 0.0)
    t_end = float(data["t"][-1]) + period
    meta.update(
        outcome="truncated",
        reason=f"log truncated: the run stopped without saving its log (killed?); {n} ticks "
        f"to t = {t_end:.3f} s kept in {len(parts)} chunks",
        t_end=t_end,
        ticks=n,
    )
    final = {"final_qpos": data["qpos"][-1].copy(), "final_qvel": data["qvel"][-1].copy()}
    return RunLog.from_arrays(meta, {**data, **final})


def load_log(path: str | Path) -> RunLog:
    """Read a run log from its ``log.npz`` or from the run's output directory; a run killed
    before it saved ``log.npz`` is read from its chunks (outcome "truncated")."""
    p = Path(path)
    if p.is_dir():
        p = p / LOG_FILE
    if not p.exists() and p.name == LOG_FILE and (p.parent / CHUNK_DIR).is_dir():
        return _load_chunks(p.parent)
    if not p.exists():
        raise LogError(f"{p}: run log not found")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise LogError(f"{p}: not a readable .npz file: {exc}") from None
    if "meta_json" not in data:
        raise LogError(f"{p}: meta_json: missing (not a cfmpc run log)")
    try:
        meta = json.load(io.StringIO(str(data.pop("meta_json"))))
    except json.JSONDecodeError as exc:
        raise LogError(f"{p}: meta_json: invalid JSON: {exc}") from None
    if meta.get("format") != FORMAT:
        raise LogError(f"{p}: meta_json.format: expected {FORMAT!r}, got {meta.get('format')!r}")
    missing = [name for name in ARRAY_FIELDS if name not in data]
    if missing:
        raise LogError(f"{p}: missing arrays {missing}")
    return RunLog.from_arrays(meta, data)
