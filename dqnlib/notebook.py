"""Execute a notebook top to bottom with parameter overrides (papermill's convention, no papermill).

The notebook's first cell tagged ``parameters`` holds the defaults; overrides are injected as a new
cell right after it, so a test or CI can run a notebook with tiny budgets. ``normalize`` strips what
changes on every run (execution timestamps, the kernel's Python version), so re-executing an
unchanged notebook leaves its file, and git, unchanged.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

# Notebook-level metadata kept as written; anything else a kernel adds is dropped.
VOLATILE_CELL_METADATA = ("execution", "collapsed", "scrolled", "ExecuteTime")


def normalize(nb):
    """Drop volatile metadata in place (and return ``nb``): per-cell execution timestamps and
    the kernel's exact Python version, which differ between runs and machines.

    >>> import nbformat
    >>> nb = nbformat.v4.new_notebook()
    >>> nb.cells = [nbformat.v4.new_code_cell("1", metadata={"execution": {"t": "x"}, "tags": []})]
    >>> nb.metadata["language_info"] = {"name": "python", "version": "3.11.7"}
    >>> dict(normalize(nb).cells[0].metadata), dict(nb.metadata["language_info"])
    ({'tags': []}, {'name': 'python'})
    """
    for cell in nb.cells:
        for key in VOLATILE_CELL_METADATA:
            cell.metadata.pop(key, None)
        if cell.get("outputs"):
            cell.outputs = merge_streams(cell.outputs)
    info = nb.metadata.get("language_info")
    if isinstance(info, dict):
        info.pop("version", None)
    nb.metadata.pop("widgets", None)  # ipywidgets state: per-run model ids
    return nb


def merge_streams(outputs: list) -> list:
    """Adjacent stream outputs of the same stream joined into one (a new list).

    The kernel sends stdout in chunks on a timer, so one ``print`` can arrive as one output or
    as two (its text, then its newline) depending on the machine's load; joined, the saved
    notebook is the same either way (Jupyter shows adjacent streams as one block anyway).

    >>> import nbformat
    >>> out = [nbformat.v4.new_output("stream", name="stdout", text="a"),
    ...        nbformat.v4.new_output("stream", name="stdout", text="\\n"),
    ...        nbformat.v4.new_output("display_data", data={"text/plain": "x"}),
    ...        nbformat.v4.new_output("stream", name="stdout", text="b\\n")]
    >>> [o.get("text") for o in merge_streams(out)]
    ['a\\n', None, 'b\\n']
    """

    def text(out) -> str:
        return "".join(out["text"]) if isinstance(out["text"], list) else out["text"]

    merged: list = []
    for out in outputs:
        prev = merged[-1] if merged else None
        if (
            out.get("output_type") == "stream"
            and prev is not None
            and prev.get("output_type") == "stream"
            and prev.get("name") == out.get("name")
        ):
            joined = type(prev)(prev)  # a copy: the caller's outputs stay as they were
            joined["text"] = text(prev) + text(out)
            merged[-1] = joined
        else:
            merged.append(out)
    return merged


def write_if_changed(nb, path: str | Path) -> bool:
    """Write ``nb`` (normalized) to ``path`` only if its text differs; True if written."""
    import nbformat

    path = Path(path)
    text = nbformat.writes(normalize(nb))
    if not text.endswith("\n"):
        text += "\n"
    if path.is_file() and path.read_text() == text:
        return False
    path.write_text(text)
    return True


def execute_notebook(
    path: str | Path,
    overrides: dict[str, Any] | None = None,
    out: str | Path | None = None,
    timeout: int = 1800,
    cwd: str | Path | None = None,
):
    """Run ``path`` in a fresh kernel; returns the executed notebook (and writes it to ``out``).

    Args:
        path: the .ipynb file.
        overrides: variable -> value; each becomes ``name = repr(value)`` in an injected cell.
        out: where to save the executed notebook, normalized, only if its text changed (None:
            not saved).
        timeout: seconds allowed per cell.
        cwd: working directory of the kernel (default: the notebook's folder).

    Raises:
        ValueError: overrides were given but the notebook has no cell tagged 'parameters'.
        nbclient.exceptions.CellExecutionError: a cell failed (the message shows which).
    """
    import nbformat
    from nbclient import NotebookClient

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    if overrides:
        idx = next(
            (
                i
                for i, c in enumerate(nb.cells)
                if "parameters" in c.get("metadata", {}).get("tags", [])
            ),
            None,
        )
        if idx is None:
            raise ValueError(f"{path}: no cell tagged 'parameters' to override")
        src = "# Injected parameters\n" + "\n".join(f"{k} = {v!r}" for k, v in overrides.items())
        cell = nbformat.v4.new_code_cell(src, metadata={"tags": ["injected-parameters"]})
        nb.cells.insert(idx + 1, cell)
    client = NotebookClient(
        nb,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(cwd or path.parent)}},
    )
    # The kernel inherits our environment: CI's MPLBACKEND=Agg would drop every inline figure.
    saved = os.environ.get("MPLBACKEND")
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    try:
        client.execute()
    finally:
        if saved is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = saved
    normalize(nb)
    if out is not None:
        write_if_changed(nb, out)
    return nb
