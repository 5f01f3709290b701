"""``python -m octarm_mj.bench``: :func:`octarm_mj.cli.bench.main`."""

if __name__ == "__main__":
    from octarm_mj.cli.bench import main

    raise SystemExit(main())
