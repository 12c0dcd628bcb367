# Exercised by tests/test_train_curves.py
"""Training curves as TensorBoard event files in the run folder (`lilac train`, on by default).

Scalars written, step = epoch index (0-based):

    loss/train          mean batch loss over the epoch (normalised action units, see `training`)
    loss/validation     loss on the held-out episodes after the epoch
    learning_rate       the optimiser's learning rate during the epoch
    held_out/<metric>   the held-out quality of the best weights (`models.quality`), once, at the
                        last epoch run: reconstruction_mse, controllability, consistency, scaling, ...

Writing curves reads numbers the loop has already computed and draws no random numbers, so a run's
weights are bitwise the same with and without them. View them with
`tensorboard --logdir runs/` (one line per run folder).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path


class TrainingCurves:
    """Appends the scalars of the module docstring to an event file in `run_dir`."""

    def __init__(self, run_dir: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self._writer = SummaryWriter(log_dir=str(run_dir), flush_secs=10)

    def epoch(self, epoch: int, train_loss: float, val_loss: float, learning_rate: float) -> None:
        """The losses and learning rate of one finished epoch."""
        self._writer.add_scalar("loss/train", train_loss, epoch)
        self._writer.add_scalar("loss/validation", val_loss, epoch)
        self._writer.add_scalar("learning_rate", learning_rate, epoch)

    def held_out(self, metrics: Mapping[str, float], epoch: int) -> None:
        """The held-out quality figures (finite numbers only; NaN marks 'not measurable')."""
        for name, value in sorted(metrics.items()):
            if isinstance(value, (int, float)) and math.isfinite(value):
                self._writer.add_scalar(f"held_out/{name}", float(value), epoch)

    def close(self) -> None:
        """Flush everything to disk and close the event file."""
        self._writer.close()
