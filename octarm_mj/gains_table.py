"""``python -m octarm_mj.gains_table``: :func:`octarm_mj.cli.gains_table.main`."""

if __name__ == "__main__":
    from octarm_mj.cli.gains_table import main

    raise SystemExit(main())
