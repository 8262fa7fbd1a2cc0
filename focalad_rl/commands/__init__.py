"""The ``focalad-rl`` subcommands, one module each: the command line's layer (arguments, printing, exit status).

Each module exposes what :mod:`focalad_rl.cli` reads: ``CONFIG`` (the config dataclass), ``add_arguments(parser)``,
optional ``REMOVED_FLAGS``, ``OUT_IS_FILE`` and ``DATA_PARALLEL``, and ``run(args, config, run_dir) -> int``. The
work itself lives below: training loops in :mod:`focalad_rl.algos`, rollouts and scoring in
:mod:`focalad_rl.evaluation`, dataset collection in :mod:`focalad_rl.data`, the report in :mod:`focalad_rl.report`.
"""
