"""A run's files: atomic writes, the JSON layout, safe (``weights_only``) torch loading, and the
CSV logs (episodes.csv, validation.csv).

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> atomic_write_text(d / "x.txt", "hello")
>>> (d / "x.txt").read_text()
'hello'
"""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import pickle
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .rundir import pause_for_tests, refuse_link

EPISODE_FIELDS = (
    "episode",
    "steps",
    "frames",
    "return",
    "length",
    "epsilon",
    "wall_time",
    "mean_loss",
    "early_stop",
)
"""episodes.csv's columns. ``early_stop``: 0 the episode ran to its end, 1 the negative-reward
stop cut it (NegativeRewardTermination), 2 the car left a tile behind (TileSkipTermination)."""


RESTORE = "restore it (e.g. from git) or start the run afresh with --overwrite"
"""What to do about a damaged file of a run."""


class CheckpointError(ValueError):
    """A checkpoint or model file that cannot be used: missing, corrupt, unsafe or mismatched."""


# --- atomic writes -----------------------------------------------------------------------------


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a crash leaves either the old or the new file, whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; a run's files are meant to be shared
        pause_for_tests(f"atomic-write:{path.name}")
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):  # e.g. a full disk: say which file, and that the old one stays
            raise OSError(
                e.errno,
                f"could not write {path} ({e.strerror or e}); "
                f"the previous {path.name}, if any, is intact",
            ) from e
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` through :func:`atomic_write_bytes`."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


# --- JSON --------------------------------------------------------------------------------------


def json_text(obj: Any, indent: int = 2) -> str:
    """JSON with one object key per line and every list that holds no object on one line.

    An evaluation's per-episode lists (seeds, returns, poses) take a line each rather than a
    line per number, about a third of ``json.dumps(obj, indent=2)``; the data is the same.

    >>> print(json_text({"n": 2, "returns": [1.5, -2.0], "poses": [[0, 1], [2, 3]], "s": {}}))
    {
      "n": 2,
      "returns": [1.5, -2.0],
      "poses": [[0, 1], [2, 3]],
      "s": {}
    }
    >>> print(json_text([{"a": 1}, {"b": [True, None]}]))
    [
      {
        "a": 1
      },
      {
        "b": [true, null]
      }
    ]
    """

    def holds_object(x: Any) -> bool:
        if isinstance(x, dict):
            return True
        return isinstance(x, list | tuple) and any(holds_object(v) for v in x)

    def dump(x: Any, level: int) -> str:
        pad, inner = " " * indent * level, " " * indent * (level + 1)
        if isinstance(x, dict) and x:
            # a key as json.dumps writes it: 1 -> "1", True -> "true", None -> "null"
            items = [f"{inner}{json.dumps(k if isinstance(k, str) else json.dumps(k))}: "
                     f"{dump(v, level + 1)}" for k, v in x.items()]  # fmt: skip
            return "{\n" + ",\n".join(items) + "\n" + pad + "}"
        if isinstance(x, list | tuple) and holds_object(x):
            return "[\n" + ",\n".join(inner + dump(v, level + 1) for v in x) + "\n" + pad + "]"
        return json.dumps(x)

    return dump(obj, 0)


def save_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json_text(obj) + "\n")


def load_json(path: str | os.PathLike) -> Any:
    """The parsed file; ``ValueError`` naming the file if it is not valid JSON."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e


# --- torch files: data only, never code --------------------------------------------------------


def safe_load(path: str | os.PathLike, map_location: Any = "cpu") -> Any:
    """``torch.load(weights_only=True)``: tensors and plain containers only, never code.

    Raises:
        CheckpointError: naming the file, if it is missing, corrupt or holds anything but data.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        detail = _unpickling_detail(str(e))
        if "Unsupported operand" in detail:  # garbage bytes, not a forbidden object
            raise CheckpointError(f"{path}: corrupt or not a torch file ({detail})") from e
        raise CheckpointError(
            f"{path}: refused to load: it holds objects other than tensors and plain data "
            f"(weights_only=True). Detail: {detail}"
        ) from e
    except Exception as e:  # random bytes also give IndexError, KeyError, ... from the unpickler
        raise CheckpointError(
            f"{path}: corrupt or not a torch file ({type(e).__name__}: {e})"
        ) from e


def _unpickling_detail(message: str) -> str:
    """The informative part of torch's weights_only error: what was refused. Torch's own advice
    (re-run with ``weights_only=False``, i.e. run the file's code) is never passed on."""
    for line in message.splitlines():
        i = line.lower().find("unsupported ")
        if i >= 0:
            return line[i:].split(". Please")[0].strip()
    lines = [
        ln.strip()
        for ln in message.splitlines()
        if ln.strip() and "weights_only" not in ln and "Weights only" not in ln
    ]
    return lines[0] if lines else "unpickling failed"


def to_torch_tree(obj: Any) -> Any:
    """numpy arrays -> tensors, recursively (weights_only loading accepts tensors, not arrays)."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj))}
    if isinstance(obj, dict):
        return {k: to_torch_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(to_torch_tree(v) for v in obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def from_torch_tree(obj: Any) -> Any:
    """Inverse of :func:`to_torch_tree`."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: from_torch_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(from_torch_tree(v) for v in obj)
    return obj


def load_into(module: torch.nn.Module, state: dict, path: str | os.PathLike) -> None:
    """``module.load_state_dict`` with a clear error naming the file and the shape mismatch."""
    try:
        module.load_state_dict(state)
    except RuntimeError as e:
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        raise CheckpointError(
            f"{path}: weights do not fit this network ({'; '.join(lines[1:4]) or lines[0]})"
        ) from e


# --- CSV logs ----------------------------------------------------------------------------------


def append_episodes(path: str | os.PathLike, rows: Iterable[dict[str, Any]],
                    fields: Sequence[str] = EPISODE_FIELDS) -> None:  # fmt: skip
    """Append rows to ``episodes.csv`` (header written on creation) and flush to disk
    (``fields``: EPISODE_FIELDS, and ``env`` after them for a run of several envs)."""
    append_rows(path, rows, fields)


def append_rows(path: str | os.PathLike, rows: Iterable[dict[str, Any]], fields) -> None:
    """Append rows to a CSV log with the given columns (header on creation), flushed. The log
    is opened without following a link (a link: LinkedFileError).

    Raises:
        OSError: naming the file, e.g. a full disk.
    """
    path = Path(path)
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags | getattr(os, "O_NOFOLLOW", 0), 0o644)
    except OSError as e:
        if e.errno == errno.ELOOP:
            refuse_link(path)
        raise OSError(e.errno, f"could not open {path} ({e.strerror or e})") from e
    try:
        with os.fdopen(fd, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(fields))
            if os.fstat(f.fileno()).st_size == 0:
                w.writeheader()
            for row in rows:
                w.writerow({k: row.get(k, "") for k in fields})
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:  # a full disk: say which file; a resume drops a row cut short
        raise OSError(
            e.errno,
            f"could not append to {path} ({e.strerror or e}); resume from the last "
            "checkpoint once it is fixed",
        ) from e


def read_rows(path: str | os.PathLike) -> tuple[list[str], list[dict[str, str | None]]]:
    """A CSV log's header and rows as text (a row cut short holds None for its missing
    fields); ``([], [])`` for a missing file. Not through a link (LinkedFileError).

    Raises:
        ValueError: naming the file, if it is not a text CSV file.
    """
    path = refuse_link(path)
    if not path.exists():
        return [], []
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            return list(reader.fieldnames or []), list(reader)
    except (UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{path}: not a CSV log ({type(e).__name__}: {e}); {RESTORE}") from e


def write_rows(path: str | os.PathLike, header: Sequence[str], rows: Iterable[dict]) -> None:
    """Write a CSV log (``\\r\\n`` line ends, as ``append_rows`` writes them) atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(header), lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def truncate_rows(
    path: str | os.PathLike,
    keep: Callable[[dict[str, str]], bool] | None = None,
    *,
    first: int | None = None,
    fields: Sequence[str] | None = None,
) -> None:
    """Rewrite a CSV log with only the rows a resume keeps (it redoes the rest): the ``first``
    ones where given, then those for which ``keep(row)`` is true. ``fields``: the header to
    write (default the file's own). A missing file stays missing.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = p.write_text("steps,mean\\r\\n10,1.5\\r\\n20,2.5\\r\\n30,3.5\\r\\n")
    >>> truncate_rows(p, lambda r: int(r["steps"]) <= 20)
    >>> p.read_text().splitlines()
    ['steps,mean', '10,1.5', '20,2.5']
    >>> truncate_rows(p, first=1, fields=("steps", "mean", "early_stop"))
    >>> p.read_text().splitlines()
    ['steps,mean,early_stop', '10,1.5,']
    """
    path = Path(path)
    if not os.path.lexists(path):
        return
    header, rows = read_rows(path)
    if first is not None:
        rows = rows[:first]
    if keep is not None:
        rows = [r for r in rows if keep(r)]
    write_rows(path, header if fields is None else fields, rows)


def read_episodes(path: str | os.PathLike) -> list[dict[str, float]]:
    """Rows of an ``episodes.csv`` (or of ``<run_dir>/episodes.csv``) as dicts of numbers."""
    path = Path(path)
    if path.is_dir():
        path = path / "episodes.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    _, rows = read_rows(path)
    out = []
    for i, r in enumerate(rows):
        try:
            out.append({k: float(v) if v not in ("", None) else float("nan")
                        for k, v in r.items()})  # fmt: skip
        except (TypeError, ValueError) as e:  # a stray field (key None), a word for a number
            raise ValueError(
                f"{path}, line {i + 2}: not a row of numbers ({e}); {RESTORE}"
            ) from None
    return out


def rolling_mean(values: list[float] | np.ndarray, window: int = 20) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start).

    >>> rolling_mean([1, 2, 3, 4], window=2).tolist()
    [1.0, 1.5, 2.5, 3.5]
    """
    v = np.asarray(values, dtype=np.float64)
    c = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)
