"""``python -m ikkt.cli``: the ``ikkt`` command."""

from ikkt.cli import main

raise SystemExit(main())
