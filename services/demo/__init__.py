"""The paper's four demonstrations (and the suite), scripted, run end to end over Zenoh and scored.

``scenario`` holds them as data (the types, the TOML schema and loader, the shipped files),
``truth`` is the ground-truth model a run records, ``runner`` drives a scenario over the
bus (the scripted teacher), previews it in-process and runs the suite, ``evaluation``
scores a run against its truth (the segmenter offline, the baselines) and writes the
report and figures, ``cli`` is ``apprentice demo``.
"""
