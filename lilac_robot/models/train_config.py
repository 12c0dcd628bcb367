"""`TrainConfig`: the settings of one training run, their defaults, choices, help and checks.

The one declaration of the settings: `lilac train` derives its flags from these fields (name,
type, default, `choices`, `help` in each field's metadata), and `models.training` reads them.
Standard library only at import (the encoder check imports `language.encoder` when it runs), so
the CLI can build its parser without numpy or torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final

from lilac_robot.choices import (
    ACTION_SPACES,
    DEFAULT_ENCODER,
    DEFAULT_STATE_FEATURES,
    GATE_NAMES,
    SCHEDULES,
    STATE_FEATURES,
    UTTERANCE_PAIRINGS,
)
from lilac_robot.errors import UserInputError
from lilac_robot.methods import MODEL_METHODS

# Upper bounds of the integer settings (memory and time, not quality, set them).
MAXIMA: Final[dict[str, int]] = {"epochs": 100_000, "batch_size": 1_000_000, "hidden_dim": 4096, "threads": 256}
MAX_SEED: Final[int] = 2**63 - 4  # torch.manual_seed and the derived seed + 3 stay in range


def _setting(default: Any, help: str = "", choices: tuple[str, ...] | None = None) -> Any:  # noqa: A002 -- argparse's word
    """A field with its command-line help and, for a named setting, the names it may take."""
    return field(default=default, metadata={"help": help, "choices": choices})


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run (stored in config.json under "train")."""

    model: str = _setting("lilac", "which model", MODEL_METHODS)
    action_space: str = _setting("ee-delta", "ee-delta (generated data) or joint-delta (LILA import)", ACTION_SPACES)
    epochs: int = _setting(100, "passes over the training steps")
    batch_size: int = _setting(256, "steps per optimiser step")
    learning_rate: float = _setting(2e-3, "AdamW learning rate at the start of the schedule")
    weight_decay: float = _setting(1e-4, "AdamW weight decay")
    schedule: str = _setting("cosine", "learning rate: cosine to 0 over the epochs, or step (x0.1 at 50 % and 75 %)", SCHEDULES)
    hidden_dim: int = _setting(128, "width H of the hidden layers")
    val_fraction: float = _setting(0.2, "share of each intent's episodes held out (intents with < 3 episodes stay in training)")
    seed: int = _setting(0, "seeds torch, the split, the shuffles and the utterance draws")
    dart_sigma: float = _setting(0.005, "imitation only: std of the DART state perturbation (m or rad)")
    encoder: str = _setting(DEFAULT_ENCODER, "sentence encoder: the bundled default or a local sentence-transformers folder")
    gate: str = _setting("learned", "the run's default alpha gate at run time", GATE_NAMES)
    threads: int = _setting(1, "torch CPU threads")
    state_features: str = _setting(
        DEFAULT_STATE_FEATURES,
        "how tracked objects enter the state: absolute positions, offsets from the TCP, or those offsets log-compressed",
        STATE_FEATURES,
    )
    utterance_pairing: str = _setting(
        "intent",
        "which utterances a step is trained with: every phrasing of its intent in the dataset or its own episode's",
        UTTERANCE_PAIRINGS,
    )

    def validate(self) -> None:
        """One sentence per bad setting."""
        for setting in fields(self):
            choices = setting.metadata["choices"]
            value = getattr(self, setting.name)
            if choices is not None and value not in choices:
                raise UserInputError(f"unknown {setting.name.replace('_', ' ')} {value!r}; choose one of: {', '.join(choices)}")
        for name, maximum in MAXIMA.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= maximum:
                raise UserInputError(f"--{name.replace('_', '-')} must be a whole number from 1 to {maximum}, got {value}")
        if not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise UserInputError(f"--seed must be a whole number from 0 to {MAX_SEED}, got {self.seed}")
        for name, value, low in (
            ("learning-rate", self.learning_rate, "positive"),
            ("weight-decay", self.weight_decay, "non-negative"),
            ("dart-sigma", self.dart_sigma, "non-negative"),
        ):
            if not math.isfinite(value) or value < 0 or (low == "positive" and value == 0):
                raise UserInputError(f"--{name} must be a finite {low} number, got {value}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise UserInputError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        from lilac_robot.language.encoder import resolve_encoder_path

        if not self.encoder.strip() or not Path(resolve_encoder_path(self.encoder)).is_dir():
            raise UserInputError(
                f"--encoder {self.encoder!r} is neither the bundled {DEFAULT_ENCODER} nor a local sentence-transformers folder; "
                "leave it out or give such a folder"
            )
