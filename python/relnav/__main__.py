"""``python -m relnav``: the same command line as the ``relnav`` program."""

from relnav.cli import main

raise SystemExit(main())
