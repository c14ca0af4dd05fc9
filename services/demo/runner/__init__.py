"""Running scenarios: the commands of a script (``script``), the scripted teacher over the
bus (``teacher``), one scenario end to end (``scenario``), an in-process preview
(``preview``) and the suite (``suite``)."""
