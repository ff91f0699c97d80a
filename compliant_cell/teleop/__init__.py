"""Teleoperated demonstrations: leader sources (the scripted teacher), the leader service and
the recorder. The file format is the learner's (``learner.demo_file``); a whole recorded run
is ``experiments.demo``."""
