"""Scenarios as data: the types (``model``), the TOML schema and loader (``schema``), the
shipped files and the built-ins by name (``builtin``)."""
