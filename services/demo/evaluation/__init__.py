"""Scoring a run against its ground truth: the matching (``score``), the segmenter replayed
offline and the baselines (``evaluate``, ``baselines``, ``bocpd``, ``class_baseline``), the
report (``report``) and the figures (``figures``)."""
