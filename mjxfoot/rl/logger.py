"""Metrics to stdout, a JSONL file and TensorBoard (tensorboardX), one call per logged step."""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path


def drop_rows_after(path: str | os.PathLike, key: str, value: float) -> int:
    """Remove the JSONL rows whose `key` exceeds `value`: what a killed run logged after the
    checkpoint it resumes from, which the resumed run logs again (else curves run twice over
    those steps). Written atomically; returns how many rows went."""
    path = Path(path)
    if not path.exists():
        return 0
    rows = path.read_text().splitlines()
    keep = [r for r in rows if r.strip() and json.loads(r).get(key, -math.inf) <= value]
    if len(keep) != len(rows):
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text("".join(r + "\n" for r in keep))
        tmp.replace(path)
    return len(rows) - len(keep)


class MetricsLogger:
    def __init__(self, run_dir: str | os.PathLike, tensorboard: bool = True,
                 stdout_every: int = 0):
        self.run_dir = Path(run_dir)
        self.jsonl = open(self.run_dir / "metrics.jsonl", "a", buffering=1)  # noqa: SIM115
        self.stdout_every = stdout_every
        self.tb = None
        if tensorboard:
            try:
                from tensorboardX import SummaryWriter

                self.tb = SummaryWriter(str(self.run_dir / "tensorboard"))
            except ImportError:
                warnings.warn("tensorboardX is not installed: TensorBoard logging is off "
                              "(pip install tensorboardX)", stacklevel=2)
        self._count = 0

    def log(self, step: int, metrics: dict, echo: bool = False) -> None:
        clean = {k: float(v) for k, v in metrics.items()}
        self.jsonl.write(json.dumps({"env_steps": int(step), **clean}) + "\n")
        if self.tb is not None:
            for k, v in clean.items():
                if math.isfinite(v):
                    self.tb.add_scalar(k, v, int(step))
        self._count += 1
        if echo or (self.stdout_every and self._count % self.stdout_every == 0):
            shown = ", ".join(f"{k}={v:.4g}" for k, v in sorted(clean.items())
                              if k.startswith(("eval/", "train/reward", "perf/")))
            print(f"[{int(step):,} steps] {shown}", flush=True)

    def close(self) -> None:
        self.jsonl.close()
        if self.tb is not None:
            self.tb.close()


def read_jsonl(path: str | os.PathLike) -> list[dict]:
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]
