"""Metric logging: CSV files in the run folder, optionally Weights & Biases or TensorBoard.

Metric names carry a namespace, ``train/...``, ``eval/...`` or ``time/...``; the step is the
number of transitions collected. The CSV files ``metrics/<namespace>.csv`` (one row per logging
call, one column per metric) are always written; ``logger.backend=wandb`` (offline unless
``logger.mode=online``) or ``logger.backend=tensorboard`` also sends every metric to TorchRL's
logger of that backend.
"""

from __future__ import annotations

import csv
import importlib.util
import math
import os
import uuid
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

BACKENDS = ("csv", "wandb", "tensorboard")
TENSORBOARD_INSTALL = "pip install -e '.[tensorboard]'"  # or: pip install tensorboard
WANDB_MODES = ("offline", "online", "disabled")


@dataclass
class LoggerConfig:
    """The Hydra ``logger`` group: where metrics go besides the run folder's CSV files."""

    backend: str = "csv"
    project: str = "oversight_rl"
    mode: str = "offline"  # wandb only
    entity: str | None = None  # wandb only
    group: str | None = None  # wandb only
    tags: list[str] = field(default_factory=list)  # wandb only

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(
                f"logger.backend={self.backend!r} is unknown; allowed: {list(BACKENDS)}"
            )
        if self.mode not in WANDB_MODES:
            raise ValueError(f"logger.mode={self.mode!r} is unknown; allowed: {list(WANDB_MODES)}")
        if self.backend == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
            raise ValueError(_tensorboard_missing())


def _tensorboard_missing() -> str:
    return (
        "logger=tensorboard needs the tensorboard package, which is not installed; install it "
        f"with: {TENSORBOARD_INSTALL}"
    )


class CSVMetrics:
    """One CSV file per namespace, columns added as new metrics appear.

    Args:
        folder: where the files go (created).
        resume_step: when resuming, rows logged after this step (by a run that was interrupted
            after its last checkpoint) are dropped from existing files.

    Examples:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> metrics = CSVMetrics(folder)
        >>> metrics.log({"train/loss": 0.5, "time/update": 1.0}, step=10)
        >>> (folder / "train.csv").read_text().splitlines()
        ['step,loss', '10,0.5']
    """

    def __init__(self, folder: Path, resume_step: int | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.rows: dict[str, list[dict]] = defaultdict(list)
        self.columns: dict[str, list[str]] = {}
        for path in sorted(self.folder.glob("*.csv")):
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                rows = list(reader)
                self.columns[path.stem] = list(reader.fieldnames or ["step"])
            if resume_step is not None:
                rows = [r for r in rows if int(r["step"]) <= resume_step]
            self.rows[path.stem] = rows
            self._rewrite(path.stem)

    def log(self, metrics: dict[str, float], step: int) -> None:
        grouped: dict[str, dict] = defaultdict(dict)
        for name, value in metrics.items():
            namespace, _, key = name.partition("/")
            grouped[namespace][key or namespace] = value
        for namespace, values in grouped.items():
            row = {"step": int(step), **values}
            columns = self.columns.setdefault(namespace, ["step"])
            new = [k for k in values if k not in columns]
            self.rows[namespace].append(row)
            if new or not (self.folder / f"{namespace}.csv").exists():
                columns.extend(new)
                self._rewrite(namespace)
            else:
                with (self.folder / f"{namespace}.csv").open("a", newline="") as f:
                    csv.DictWriter(f, columns).writerow(_formatted(row))

    def _rewrite(self, namespace: str) -> None:
        with (self.folder / f"{namespace}.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, self.columns[namespace])
            writer.writeheader()
            writer.writerows(_formatted(r) for r in self.rows[namespace])


def _formatted(row: dict) -> dict:
    return {k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


class MetricLogger:
    """The run's metric sink: :class:`CSVMetrics` plus an optional TorchRL logger.

    Args:
        run_dir: the run folder (CSV files go to ``run_dir/metrics``).
        cfg: the logger config.
        name: the experiment name shown by the backend.
        config: the composed run config (sent to the backend as hyper-parameters).
        resume_step: see :class:`CSVMetrics`.
    """

    def __init__(
        self,
        run_dir: Path,
        cfg: LoggerConfig,
        name: str,
        config: dict | None = None,
        resume_step: int | None = None,
    ) -> None:
        self.csv = CSVMetrics(Path(run_dir) / "metrics", resume_step)
        self.backend = _make_backend(Path(run_dir), cfg, name) if cfg.backend != "csv" else None
        if self.backend is not None and config is not None:
            self.backend.log_hparams(config)

    def log(self, metrics: dict[str, float], step: int) -> None:
        clean = {k: float(v) for k, v in metrics.items()}
        self.csv.log(clean, step)
        if self.backend is not None:
            finite = {k: v for k, v in clean.items() if math.isfinite(v)}
            if hasattr(self.backend, "log_metrics"):
                self.backend.log_metrics(finite, step=step)
            else:
                for name, value in finite.items():
                    self.backend.log_scalar(name, value, step=step)

    def close(self) -> None:
        if self.backend is not None and hasattr(self.backend, "experiment"):
            finish = getattr(self.backend.experiment, "finish", None) or getattr(
                self.backend.experiment, "close", None
            )
            if finish is not None:
                finish()


def _make_backend(run_dir: Path, cfg: LoggerConfig, name: str):
    if cfg.backend == "wandb":
        from torchrl.record.loggers.wandb import WandbLogger

        # one id per run folder, so that a resumed run continues the same W&B run
        id_file = run_dir / "wandb_id.txt"
        run_id = id_file.read_text().strip() if id_file.exists() else uuid.uuid4().hex[:12]
        id_file.write_text(run_id + "\n")
        os.environ.setdefault("WANDB_SILENT", "true")
        return WandbLogger(
            exp_name=name,
            offline=cfg.mode == "offline",
            save_dir=str(run_dir),
            id=run_id,
            project=cfg.project,
            entity=cfg.entity,
            group=cfg.group,
            tags=list(cfg.tags),
            mode=cfg.mode,
        )
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError as err:
        raise ValueError(_tensorboard_missing()) from err
    from torchrl.record.loggers.tensorboard import TensorboardLogger

    return TensorboardLogger(exp_name=name, log_dir=str(run_dir / "tensorboard"))
