"""``python -m modfit``: the ``modfit`` command."""

from modfit.cli.main import main

raise SystemExit(main())
