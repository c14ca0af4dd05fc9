"""Behavior segmentation: the numpy core (no Zenoh), ``apprentice segment``, the service.

The core's public API is in :mod:`services.segmenter.core`.
"""
