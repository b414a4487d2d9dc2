"""The command line's parts; ``addon/batch.py`` is its entry point and its documentation.

    errors.py      exit statuses, UsageError (2), BatchError (1), Interrupted (128 + N), one-line messages
    arguments.py   the parser, and property_flags(): the flag of every panel property
    properties.py  each property's value for a run: flag, else the file, else Blender's setting, else default
    scene.py       opening the .blend, choosing the objects to bake
    signals.py     SIGINT/SIGTERM/SIGHUP, held back while files are renamed into place
    progress.py    the core's progress on stderr
    files.py       where a run writes: checks, and the messages of write failures (disk full)
    report.py      report.json
    run.py         one bake: resolve, bake with the engine, stage, report, commit

Sharded bakes, their merge and farm job templates are in ``addon/farm/``.  Only the standard
library is imported at module level here (bpy and numpy inside functions), so ``python3 -m
addon.batch`` can start in a Python without them and re-run itself with the project's .venv.
"""
