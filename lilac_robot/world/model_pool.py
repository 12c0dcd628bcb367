# Exercised by tests/test_world_bench.py, tests/test_world_render.py
"""The pool of scene models: each World gets a model no other World holds, reused once released."""

from __future__ import annotations

import copy
import functools
import sys
import threading
from typing import Final

import mujoco
import numpy as np

from lilac_robot.world.scene_build import compiled_scene

_RESTORED_ARRAY_MAX_BYTES: Final[int] = 1 << 16
_scene_models: list[mujoco.MjModel] = []  # every scene model handed out, for reuse once unreferenced
_scene_models_lock = threading.Lock()


def build_model() -> mujoco.MjModel:
    """A scene model for one World, equal to the compiled scene and referenced by nothing else.

    Each World may change its own model (the grasp assist writes weld poses and collision bits),
    so Worlds never share one. Copying the compiled scene is slow (52 MB, mostly the arm's visual
    meshes and their bounding-volume trees; docs/benchmarks.md), so a model that nothing references any more
    (its World and every MjData, renderer or caller holding it are gone: CPython's reference
    count says so) is handed out again instead, after every field a caller could have changed is
    restored from the compiled scene: all arrays below 64 kB and the physics options. The mesh,
    bounding-volume and texture arrays above that size are never written by this package.
    """
    template = compiled_scene()
    unreferenced = _unreferenced_refcount()
    with _scene_models_lock:
        for model in _scene_models:
            if sys.getrefcount(model) == unreferenced:
                _restore_from(model, template)
                return model
        model = copy.copy(template)
        _scene_models.append(model)
        return model


@functools.lru_cache(maxsize=1)
def _unreferenced_refcount() -> int:
    """What `sys.getrefcount` reports, in `build_model`'s loop, for a list item nothing else holds.

    Measured on a probe rather than assumed (the list, the loop variable and the call's argument:
    3 on CPython 3.10-3.13), so an interpreter that counts differently cannot make a model someone
    still holds look free.
    """
    count = 0
    for item in [object()]:
        count = sys.getrefcount(item)
    return count


@functools.lru_cache(maxsize=1)
def _restorable_arrays() -> tuple[str, ...]:
    """Names of the compiled scene's array fields under `_RESTORED_ARRAY_MAX_BYTES`."""
    template = compiled_scene()
    names = []
    for name in dir(template):
        value = getattr(template, name) if not name.startswith("_") else None
        if isinstance(value, np.ndarray) and value.nbytes < _RESTORED_ARRAY_MAX_BYTES:
            names.append(name)
    return tuple(names)


def _restore_from(model: mujoco.MjModel, template: mujoco.MjModel) -> None:
    """Write the template's small arrays and physics options back into a reused `model`."""
    for name in _restorable_arrays():
        np.copyto(getattr(model, name), getattr(template, name))
    for name in dir(template.opt):
        if not name.startswith("_"):
            setattr(model.opt, name, getattr(template.opt, name))
