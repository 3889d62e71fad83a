"""Loaded by each worker process of a sweep's local Dask cluster when it starts (Dask's
``preload``), a worker the nanny restarts after a crash included.

Ctrl-C in a terminal reaches the whole process group.  Only the sweep's own process acts on it
(it asks every run to stop with a checkpoint); a worker must ignore it, or it dies with a
KeyboardInterrupt and its run keeps no stop checkpoint.  A worker started by the sweep inherits
the ignored SIGINT from it, but a restarted one is started later, while the sweep handles
SIGINT, and so would not: this module makes every worker ignore it.
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker) -> None:
    """Dask's preload hook: ignore SIGINT in this worker process (its main thread runs it)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
