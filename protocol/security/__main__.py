"""``python -m protocol.security``: see :mod:`protocol.security.cli`."""

from protocol.security.cli import main

raise SystemExit(main())
