"""The ``wrenchcal`` console script: one linear-algebra thread per process, then :func:`wrenchcal.cli.main`.

wrenchcal's linear algebra is many small problems (the fits' 400 x 60
Jacobians, DETMAX's 6 x m blocks, batched in chunks).  A multi-threaded BLAS
gains little on them and, on a machine whose cores are busy (another job, a
sweep's other workers, a laptop's browser), its spinning threads make them
tens of times slower: measured on the project's 2-core machine with other work
running, one 415 x 55 singular value decomposition took 0.4 s with two
OpenBLAS threads against 1 ms with one, and ``calibrate`` 24 s against 9.7 s.
Parallel work goes through processes instead (``sweep --workers``,
``reproduce --workers``, Dask), which inherit this setting.

So the command line sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``,
``MKL_NUM_THREADS``, ``BLIS_NUM_THREADS`` and ``VECLIB_MAXIMUM_THREADS`` to 1
before numpy is loaded, unless the user has set any of them: a user who wants a
threaded BLAS sets e.g. ``OPENBLAS_NUM_THREADS=4`` and gets it.  The Python API
(``import wrenchcal``) never changes the environment.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from typing import Any

#: The variables that set the thread count of the BLAS/OpenMP libraries numpy and scipy may load.
THREAD_VARIABLES: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def single_thread_default(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Set every :data:`THREAD_VARIABLES` to ``"1"`` unless one of them is set already.

    Returns
    -------
    bool
        True if the variables were set, False if the user's setting was kept.
    """
    if any(name in environ for name in THREAD_VARIABLES):
        return False
    for name in THREAD_VARIABLES:
        environ[name] = "1"
    return True


def main() -> Any:
    """The console script: the thread default (before numpy loads), then the command line.

    A Ctrl-C while the command line's modules load (numpy, scipy and click take
    a few tenths of a second) ends as one inside a command does: ``wrenchcal:
    interrupted`` on stderr and exit status 130, without a traceback.
    """
    single_thread_default()
    try:
        from wrenchcal.cli import main as cli_main
    except KeyboardInterrupt:
        from wrenchcal.errors import EXIT_INTERRUPTED

        sys.stderr.write("wrenchcal: interrupted\n")
        return EXIT_INTERRUPTED
    return cli_main()
