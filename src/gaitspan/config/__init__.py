"""Typed configs that import neither torch nor MuJoCo, so `gaitspan --help` and the CLI's parsing stay fast.

* ``robots``: the robot names (a Literal, so the CLI lists the choices).
* ``env``: the env, its commands and its domain randomisation.
* ``rewards``: the task reward table, H-SLIP and the self-anchored terms.
* ``eval``: speed sweeps and the report.
* ``grow``: `gaitspan grow`'s options and presets.
* ``train_seed``: `gaitspan train-seed`'s options.
* ``compare``: `gaitspan compare`'s options and its method table.

The modules that run these configs re-export them (``gaitspan.envs.locomotion.EnvConfig`` is this
``EnvConfig``), so either import path names the same class.
"""
