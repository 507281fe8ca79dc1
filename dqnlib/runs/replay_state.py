"""The replay buffer saved with a checkpoint: ``replay-*.pt`` and its content-addressed chunks.

A replay file holds the buffer's small entries (counters, RNG state) and, for each large array,
the names of the chunk files under ``replay_chunks/`` that hold it. A chunk is named by its
content, so a checkpoint writes only the chunks that changed since the last one, not the GBs of
the whole ring.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..replay.base import check_memory
from .files import (
    CheckpointError,
    atomic_torch_save,
    atomic_write_bytes,
    from_torch_tree,
    safe_load,
    to_torch_tree,
)
from .rundir import REPLAY_CHUNKS, is_replay_file, refuse_link

CHUNK_BYTES = 16 << 20
"""Arrays of a replay state at least this large are stored in chunks of about this size."""


def _chunk_name(part: np.ndarray) -> str:
    """A chunk's file name: sha256 of its dtype, shape and bytes (equal names, equal arrays)."""
    h = hashlib.sha256(f"{part.dtype.str}{part.shape}".encode())
    h.update(memoryview(np.ascontiguousarray(part)).cast("B"))
    return f"{h.hexdigest()[:40]}.npy"


def save_replay_state(state: dict[str, Any], run_dir: str | os.PathLike, name: str) -> None:
    """Write a replay buffer's ``state_dict`` as ``run_dir/name``: its small entries, and for
    each array of at least CHUNK_BYTES the names of the chunk files (row blocks of about that
    size, under ``run_dir/replay_chunks/``, named by their content) that hold it. A chunk that
    is on disk already is not written again: a replay ring changes only where it was written
    since the last checkpoint, so a checkpoint writes that part, not the whole GBs. Every file
    is written atomically and a chunk is never changed, so a kill at any point leaves the
    previous replay file whole with all its chunks (:func:`remove_replays` removes the chunks
    no kept replay file names). The arrays are read in place (no copy)."""
    run_dir = Path(run_dir)
    chunk_dir = refuse_link(run_dir / REPLAY_CHUNKS)  # chunks go into the run dir, nowhere else
    out: dict[str, Any] = {}
    for key, v in state.items():
        if not (isinstance(v, np.ndarray) and v.ndim >= 1 and v.nbytes >= CHUNK_BYTES):
            out[key] = v
            continue
        rows = max(1, CHUNK_BYTES // max(1, v[:1].nbytes))
        names = []
        for i in range(0, len(v), rows):
            part = v[i : i + rows]
            chunk = _chunk_name(part)
            if not (chunk_dir / chunk).is_file():
                buf = io.BytesIO()
                np.save(buf, np.ascontiguousarray(part), allow_pickle=False)
                atomic_write_bytes(chunk_dir / chunk, buf.getvalue())
            names.append(chunk)
        out[key] = {"__chunks__": names, "dtype": v.dtype.str, "shape": list(v.shape)}
    atomic_torch_save(to_torch_tree(out), run_dir / name)


def replay_chunks_of(path: str | os.PathLike) -> set[str]:
    """The chunk files a replay file (save_replay_state's) names; none for an older, whole one."""
    tree = safe_load(path)
    return {c for v in tree.values() if isinstance(v, dict) and "__chunks__" in v
            for c in v["__chunks__"]}  # fmt: skip


def load_replay_state(run_dir: str | os.PathLike, name: str) -> dict[str, Any]:
    """The ``state_dict`` that save_replay_state wrote as ``run_dir/name`` (or an older replay
    file holding the whole arrays), each chunk checked against its content name. What the
    file says of each array (its dtype and shape) is checked, and its size against this
    machine's memory, before anything is allocated.

    Raises:
        CheckpointError: a chunk missing, unreadable, or not what its name says; an array the
            file describes that cannot be one (or is larger than memory); a file or the chunk
            folder that is a symbolic link.
    """
    run_dir = Path(run_dir)
    path = refuse_link(run_dir / name)
    state = from_torch_tree(safe_load(path))
    for key, v in list(state.items()):
        if not (isinstance(v, dict) and "__chunks__" in v):
            continue
        arr = np.empty(*_claimed_array(v, f"{path}: array {key!r}"))
        at = 0
        for chunk in v["__chunks__"]:
            part = _load_chunk(run_dir, str(chunk), f"{path}: chunk {chunk} of {key!r}")
            if _chunk_name(part) != chunk or at + len(part) > len(arr) or part.dtype != arr.dtype:
                raise CheckpointError(f"{run_dir / REPLAY_CHUNKS / chunk}: not the chunk of "
                                      f"{key!r} its name says")  # fmt: skip
            arr[at : at + len(part)] = part
            at += len(part)
        if at != len(arr):
            raise CheckpointError(f"{run_dir / name}: the chunks of {key!r} hold {at} of "
                                  f"{len(arr)} rows")  # fmt: skip
        state[key] = arr
    return state


def _claimed_array(v: dict[str, Any], where: str) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and dtype a replay file gives a chunked array, checked: whole numbers, a plain
    numeric dtype, a size this machine's memory holds."""
    shape, chunks = v.get("shape"), v.get("__chunks__")
    ok = isinstance(shape, list | tuple) and len(shape) >= 1 and isinstance(chunks, list)
    ok = ok and all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape)
    try:
        dtype = np.dtype(v.get("dtype"))
    except (TypeError, ValueError):
        dtype = None
    if not ok or dtype is None or dtype.kind not in "biuf":
        raise CheckpointError(f"{where}: shape {shape!r} dtype {v.get('dtype')!r} is not an "
                              "array of numbers: not a replay file of this project")  # fmt: skip
    try:
        check_memory(int(np.prod(shape, dtype=object)) * dtype.itemsize, f"{where} ({shape})")
    except ValueError as e:
        raise CheckpointError(str(e)) from None
    return tuple(shape), dtype


def _load_chunk(run_dir: Path, chunk: str, where: str) -> np.ndarray:
    """One chunk file, as plain data only (never a pickle), any failure named by ``where``."""
    if "/" in chunk or chunk in ("", ".", ".."):
        raise CheckpointError(f"{where}: not a chunk file name")
    path = refuse_link(run_dir / REPLAY_CHUNKS / chunk)
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise CheckpointError(f"{where}: {path} is missing") from None
    except EOFError:
        raise CheckpointError(f"{where}: {path} is empty or cut short") from None
    except ValueError as e:
        if "allow_pickle" in str(e):  # numpy's advice (load it unsafely) is not passed on
            raise CheckpointError(f"{where}: {path} holds pickled objects, not plain "
                                  "numbers; refused (it is never unpickled)") from None  # fmt: skip
        raise CheckpointError(f"{where}: {path} is not an array file ({e})") from None
    except Exception as e:  # OSError, and whatever a damaged header raises
        raise CheckpointError(f"{where}: {path} unreadable ({type(e).__name__}: {e})") from None


def remove_replays(run_dir: str | os.PathLike, keep: str | None) -> None:
    """Remove the replay files in ``run_dir`` other than ``keep`` (the one the current
    checkpoint names), and the chunks (and chunk temp files) that ``keep`` does not name.
    A replay_chunks/ that is a link is refused before anything is removed (LinkedFileError);
    a link among the files is removed itself, never what it points to."""
    run_dir = Path(run_dir)
    chunk_dir = refuse_link(run_dir / REPLAY_CHUNKS)
    for p in run_dir.iterdir():
        if is_replay_file(p.name) and p.name != keep:
            p.unlink()
    if chunk_dir.is_dir():
        kept = replay_chunks_of(run_dir / keep) if keep else set()
        for p in chunk_dir.iterdir():
            if p.name not in kept:
                p.unlink()
        if not kept:
            chunk_dir.rmdir()
