"""Run every notebook here top to bottom with tiny settings (what CI does), outputs discarded.

    python experiments/notebooks/execute.py [NAME.ipynb ...]

Each runs in a fresh kernel in a temporary folder (its runs/ and out/ go there), with
MJXFOOT_NOTEBOOK_TINY=1; a failing cell fails the run and names the notebook. The notebooks in
git carry no outputs (`tests/test_notebooks.py` checks).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent


def execute(path: Path, timeout_s: int = 1800) -> float:
    book = nbformat.read(path, as_version=4)
    os.environ["MJXFOOT_NOTEBOOK_TINY"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        NotebookClient(book, timeout=timeout_s, kernel_name="python3",
                       resources={"metadata": {"path": tmp}}).execute()
        return time.perf_counter() - start


def main(names: list[str]) -> int:
    paths = [HERE / n for n in names] if names else sorted(HERE.glob("*.ipynb"))
    for path in paths:
        print(f"{path.name}: running", flush=True)
        print(f"{path.name}: ok in {execute(path):.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
