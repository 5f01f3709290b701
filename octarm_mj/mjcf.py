"""``python -m octarm_mj.mjcf``: writes ``models/`` (:func:`octarm_mj.plant.mujoco.mjcf.main`)."""

if __name__ == "__main__":
    from octarm_mj.plant.mujoco.mjcf import main

    raise SystemExit(main())
