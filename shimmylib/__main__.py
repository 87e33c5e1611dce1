"""``python -m shimmylib`` is the ``shimmy`` command."""

from .cli import main

raise SystemExit(main())
