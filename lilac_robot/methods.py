# Exercised by tests/test_faults_arguments.py
"""The methods compared: one id per controller, and which of them a trained model drives.

`METHODS` is the order evaluations, reports and the CLI list them in. The latent-action methods
(`LATENT_METHODS`) decode a 2-D joystick input through a learned basis; `MODEL_METHODS` are those
that need a run from `lilac train` (the model kinds); `endeff` is the plain end-effector baseline.
"""

from __future__ import annotations

from typing import Final

METHODS: Final[tuple[str, ...]] = ("lilac", "lila", "endeff", "nolang", "imitation")
LATENT_METHODS: Final[tuple[str, ...]] = ("lilac", "lila", "nolang")
MODEL_METHODS: Final[tuple[str, ...]] = LATENT_METHODS + ("imitation",)
LANGUAGE_METHODS: Final[tuple[str, ...]] = ("lilac", "lila", "imitation")
"""The methods a person starts by saying an instruction (the others start with the stick)."""
