"""``python -m acmpc_lib`` is the same as the ``acmpc`` command."""

from acmpc_lib.cli import main

raise SystemExit(main())
