"""The ``vsplan`` command line, on top of the library (:mod:`vsplan`) and the simulator (:mod:`vsplan_sim`).

Exit codes (documented in :mod:`vsplan_cli.main` and the README).
"""

EXIT_OK = 0
EXIT_ERROR = 1  # run: not converged; bench: an episode raised an error
EXIT_INPUT = 2  # bad input: one line on stderr, no traceback
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM
EXIT_PIPE = 141  # the output's reader went away (128 + SIGPIPE, as a shell reports a Unix tool's)
#: How long ``bench --scheduler`` waits for the Dask scheduler to answer [s].
SCHEDULER_TIMEOUT_S = 10.0
