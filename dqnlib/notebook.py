"""Execute a notebook top to bottom with parameter overrides (papermill's convention, no papermill).

The notebook's first cell tagged ``parameters`` holds the defaults; overrides are injected as a new
cell right after it, so a test or CI can run a notebook with tiny budgets.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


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
        out: where to save the executed notebook (None: not saved).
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
    client.execute()
    if out is not None:
        nbformat.write(nb, str(out))
    return nb
