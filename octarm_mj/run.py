"""``python -m octarm_mj.run``: :func:`octarm_mj.cli.run.main`."""

if __name__ == "__main__":
    from octarm_mj.cli.run import main
    from octarm_mj.util.interrupt import quiet_main

    quiet_main(main)
