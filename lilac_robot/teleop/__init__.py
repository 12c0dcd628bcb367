"""Teleoperation: input devices, language console, the session loop, recording."""
