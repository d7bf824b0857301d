"""Worker processes that do not outlive the process that started them.

A ``ProcessPoolExecutor`` worker waits for its next task on a pipe whose write end it holds itself (the pickled
call queue carries both ends), so when the parent is killed (SIGKILL, the OOM killer) the worker never reads an
end of file: it sleeps forever, holding its memory (≈ 400 MB for an evaluation worker with torch loaded). Pool
initialisers call :func:`exit_with_parent`, which ends the worker once its parent is gone.
"""

from __future__ import annotations

import os
import threading
import time

POLL_S = 0.5


def exit_with_parent(poll_s: float = POLL_S) -> None:
    """In a pool worker: end this process (``os._exit``) within ``poll_s`` of its parent's death. A daemon
    thread watches ``os.getppid()`` (it changes to the reaper's pid when the parent dies); the first call of a
    process starts it, later calls do nothing (a forked child, which has no copy of the thread, starts its own)."""
    global _WATCHING
    if _WATCHING == os.getpid():
        return
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="lidarnav-exit-with-parent", daemon=True).start()
    _WATCHING = os.getpid()


_WATCHING = 0  # the pid of the process whose watcher runs
