"""``python -m octarm_mj.sweep``: :func:`octarm_mj.cli.sweep.main`."""

from octarm_mj.cli.sweep import main
from octarm_mj.util.interrupt import quiet_main

quiet_main(main)
