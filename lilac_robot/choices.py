# Exercised by tests/test_train_config.py
"""The names a setting may take: what the command line offers and the configs check.

Standard library only (no numpy, no torch), so the CLI's argument parsers can list them and
`lilac --help` stays fast; the layers that use a setting import its names from here.
"""

from __future__ import annotations

from typing import Final

ACTION_SPACES: Final[tuple[str, ...]] = ("ee-delta", "joint-delta")
"""TCP deltas (6-D: m and rad per control step) or joint deltas (7-D: rad per control step)."""
SCHEDULES: Final[tuple[str, ...]] = ("cosine", "step")
"""Learning-rate schedules of `lilac train` (`models.training`)."""
GATE_NAMES: Final[tuple[str, ...]] = ("learned", "prompt", "table")
"""Alpha gates (`language.gates`, `language.prompt_gate`)."""
STATE_FEATURES: Final[tuple[str, ...]] = ("absolute", "tcp-relative", "tcp-log")
"""How tracked objects enter the state (`models.features`)."""
DEFAULT_STATE_FEATURES: Final[str] = "tcp-log"
UTTERANCE_PAIRINGS: Final[tuple[str, ...]] = ("intent", "episode")
"""Which utterances a training step is paired with (`models.samples`)."""
EPISODE_KINDS: Final[tuple[str, ...]] = ("task", "correction", "in-between", "aggregated")
"""An episode's `metadata.kind` (docs/dataset-format.md): what `lilac data merge` selects by."""
DEFAULT_ENCODER: Final[str] = "all-MiniLM-L6-v2"
"""The bundled sentence encoder (`language.encoder`)."""
