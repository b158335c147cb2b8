"""``python -m vrwarp``: the same as the ``vrwarp`` command."""

from .cli import main

raise SystemExit(main())
