"""``python -m api.cli``: the ``transient`` command."""

from . import main

raise SystemExit(main())
