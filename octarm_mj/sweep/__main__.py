"""``python -m octarm_mj.sweep``: :func:`octarm_mj.cli.sweep.main`."""

from octarm_mj.cli.sweep import main

raise SystemExit(main())
