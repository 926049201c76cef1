"""The ``handqp`` command line: one module per subcommand, each with its ``add_parser``
and ``command``; :func:`main` (:mod:`handqp.cli.main`) is the console script's entry point.

Examples::

    handqp run                       # 120 s, seed 0, wholehand-triangle
    handqp run --config pinv-chuck   # the seed paper's controller
    handqp run --controller qp --grasp chuck --steps 20000
    handqp render --steps 5000 --out episode.mp4   # offscreen video
    handqp view --config qp-chuck    # interactive MuJoCo viewer (needs a display)
    handqp plot out.npz              # cost, tip forces, torques, cube path (PNG)
    handqp bench --episodes 10 --out bench_out          # the benchmark (resumable)
    handqp bench --executor ray --address auto          # the same, as Ray tasks
    handqp bench --report bench_out                     # the report of stored episodes

Every option is checked before anything is simulated; a bad one ends the command with
a one-line message naming it and what is valid, and exit status 2 (``--debug`` shows
the traceback). Ctrl-C ends a command with exit status 130.
"""

from handqp.cli.main import main

__all__ = ["main"]
