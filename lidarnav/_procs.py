"""Worker processes that do not outlive the process that started them.

A ``ProcessPoolExecutor`` worker waits for its next task on a pipe whose write end it holds itself (the pickled
call queue carries both ends), so when the parent is killed (SIGKILL, the OOM killer) the worker never reads an
end of file: it sleeps forever, holding its memory (≈ 400 MB for an evaluation worker with torch loaded). Pool
initialisers call :func:`exit_with_parent`, which ends the worker once its parent is gone.
"""

from __future__ import annotations

import contextlib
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


@contextlib.contextmanager
def ray_session(workers: int, address: str | None, env_vars: dict):
    """Ray for a batch of tasks: the caller's session when one is running, else one joined at ``address`` (a
    cluster) or started locally with ``workers`` CPUs, shut down again on exit. ``env_vars`` go to the workers."""
    import ray

    started = False
    if not ray.is_initialized():
        env = {"env_vars": dict(env_vars)}
        if address:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, int(workers)), include_dashboard=False, log_to_driver=False, runtime_env=env)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()

