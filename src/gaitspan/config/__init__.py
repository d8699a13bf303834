"""Typed configs that import neither torch nor MuJoCo, so `gaitspan --help` and the CLI's parsing stay fast.

* ``robots``: the robot names (a Literal, so the CLI lists the choices).
* ``env``: the env, its commands and its domain randomisation.
* ``rewards``: the task reward table, H-SLIP and the self-anchored terms.
* ``actor``: the composed GaitSpan actor and its coefficient memory.
* ``learners``: PPO's and FastSAC's hyper-parameters and presets.
* ``eval``: speed sweeps and the report.
* ``grow``: `gaitspan grow`'s nested config and its presets (whole instances).
* ``train_seed``: `gaitspan train-seed`'s options.
* ``compare``: `gaitspan compare`'s options and its method table.

The modules that run these configs re-export them (``gaitspan.envs.locomotion.EnvConfig`` is this
``EnvConfig``), so either import path names the same class.
"""
