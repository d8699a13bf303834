"""The parts of the ``gaitspan`` command that `gaitspan.cli` (parse, check, dispatch) puts together:

* `checks`: option values no run can use, refused before anything heavy is imported;
* `error_lines`: every refusal as one ``error: ...`` line (tyro's usage box reflowed);
* `grow`: `gaitspan grow`'s run (backend settled, training, closing summary);
* `evaluation`: eval, report, play, curve (and where eval and report put their results);
* `utilities`: assets, robots, export.

train-seed and compare are configs of `gaitspan.config`, run by `gaitspan.train` and `gaitspan.eval`.
Light at import, like `gaitspan.config`: every module imports torch and MuJoCo only inside what runs.
"""
