"""Robot backends (simulation, libfranka) behind one protocol, and the safety filter."""

from lilac_robot.robot.base import Observation, Robot

__all__ = ["Observation", "Robot"]
