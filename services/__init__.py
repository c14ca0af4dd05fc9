"""Apprentice's processes: robot, features, segmenter, mirror, and the command line."""
