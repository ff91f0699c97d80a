"""Teleoperated demonstrations: leader sources, the leader service, the recorder, the file."""
