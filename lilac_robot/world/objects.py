"""Names of the scene's tracked objects, in the fixed order datasets and model states use.

Object positions enter model states in exactly this order (3 numbers each, base frame, metres);
datasets record the order they were written with in their metadata.
"""

from typing import Final

TRACKED_OBJECTS: Final[tuple[str, ...]] = ("banana", "basket", "bowl", "pedestal", "cup", "mug", "tray")
