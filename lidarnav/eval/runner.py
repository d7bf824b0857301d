"""One runner for every evaluation: a list of task specs in, one record per task out.

A **task** is a JSON-able dict that says everything its record depends on (world, episode, controller, fault,
configuration, weights hash, ...). Its **key** is ``spec["key"]`` when the spec has one (a short readable name,
``"office/11/dwa/none/0"``), else a hash of the spec. The task function ``fn(spec) -> dict`` must be a
module-level function (it is pickled by reference for the worker processes) and must depend on nothing but the
spec: then the records do not depend on the backend nor the number of workers, and a rerun gives the same records
(wall-clock fields aside: ``wall_s``, ``control_ms_mean``).

Backends (:func:`run_tasks`):

- ``"local"`` (default): in this process for ``workers <= 1``, else a ``ProcessPoolExecutor`` of ``workers``
  spawned processes (one thread each for numba / BLAS, no orphan left when the parent is killed);
- ``"ray"``: one Ray task per spec (``num_cpus=1``). ``ray_address`` connects to a running cluster
  (``"auto"``, ``"ray://host:10001"``); without one a local Ray instance of ``workers`` CPUs is started (and shut
  down at the end). A Ray already initialised by the caller is used as it is. Every node of a cluster needs
  lidarnav (the same version) installed: tasks are pickled by reference to their module.

Records come back in the order of ``tasks`` whatever order they finish in; each carries ``task`` (the key) and
``task_sha256`` (the hash of the spec). **Resume**: with ``record_file`` (a JSON-lines sidecar,
:mod:`lidarnav.eval.records`) every finished record is appended as it comes, and a rerun takes the records found
there whose spec hash still matches and runs only the rest (a task whose spec changed, a new controller in a
suite, runs again). The progress bar (tqdm, on stderr) counts tasks, with the resumed ones already done, and shows
the rate and the ETA.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

from lidarnav.errors import ConfigError

__all__ = ["BACKENDS", "FORMAT", "WALL_FIELDS", "run_tasks", "strip_wall", "task_key", "task_sha"]

FORMAT = "lidarnav-runner/1"
BACKENDS = ("local", "ray")
# fields of a record that measure the machine, not the episode: left out when records are compared
WALL_FIELDS = ("wall_s", "control_ms_mean")
_THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "OPENBLAS_NUM_THREADS": "1"}


def task_sha(spec: dict) -> str:
    """SHA-256 of the spec's canonical JSON (sorted keys)."""
    from lidarnav.eval.records import normalise

    blob = json.dumps(normalise(spec), sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()


def task_key(spec: dict) -> str:
    """``spec["key"]`` when given, else the first 16 hex digits of :func:`task_sha`."""
    k = spec.get("key")
    return str(k) if k is not None else task_sha(spec)[:16]


def strip_wall(rec: dict) -> dict:
    """The record without its wall-clock fields (what two runs of one task agree on)."""
    return {k: v for k, v in rec.items() if k not in WALL_FIELDS}


def _call(fn: Callable[[dict], dict], spec: dict, key: str, sha: str) -> dict:
    rec = fn(spec)
    if not isinstance(rec, dict):
        raise TypeError(f"task {key}: the task function returned {type(rec).__name__}, not a dict")
    return {"task": key, "task_sha256": sha, **rec}


def _pool_init() -> None:
    from lidarnav._procs import exit_with_parent

    exit_with_parent()  # a killed run leaves no worker behind
    for k, v in _THREAD_ENV.items():
        os.environ.setdefault(k, v)


def run_tasks(
    tasks: list[dict],
    fn: Callable[[dict], dict],
    *,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    record_file=None,
    header: dict | None = None,
    progress: bool = True,
    desc: str = "tasks",
    on_record: Callable[[dict, int, int], None] | None = None,
) -> list[dict]:
    """Run ``fn`` on every spec of ``tasks``; the records in the order of ``tasks`` (see the module docstring).

    ``record_file``: the resumable sidecar; ``header``: what every task of this evaluation shares (a sidecar with
    another header is refused with ``CheckpointError``). ``on_record(record, done, total)`` is called after each
    task finishes (not for resumed ones). ``progress``: the tqdm bar on stderr."""
    if backend not in BACKENDS:
        raise ConfigError(f"runner backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if int(workers) < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    keys = [task_key(s) for s in tasks]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ConfigError(f"task keys must be distinct; repeated: {', '.join(dup[:5])}")
    shas = [task_sha(s) for s in tasks]
    from lidarnav.eval.records import normalise

    store = None
    if record_file is not None:
        from lidarnav.eval.records import RecordStore

        store = RecordStore(Path(record_file), {"runner": FORMAT, **(header or {})}, "task")
    try:
        done: dict[str, dict] = {}
        if store is not None:
            for k, sha in zip(keys, shas, strict=True):
                rec = store.get(k)
                if rec is not None and rec.get("task_sha256") == sha:
                    done[k] = rec
        todo = [(s, k, sha) for s, k, sha in zip(tasks, keys, shas, strict=True) if k not in done]
        bar = _bar(len(tasks), len(done), desc, progress)
        try:

            def finish(rec: dict) -> None:  # records as JSON reads them back, whichever backend made them
                done[rec["task"]] = store.append(rec) if store is not None else normalise(rec)
                bar.update(1)
                if on_record is not None:
                    on_record(done[rec["task"]], len(done), len(tasks))

            if not todo:
                pass
            elif backend == "ray":
                _run_ray(fn, todo, workers, ray_address, finish)
            elif int(workers) <= 1 or len(todo) <= 1:
                for spec, k, sha in todo:
                    finish(_call(fn, spec, k, sha))
            else:
                _run_pool(fn, todo, int(workers), finish)
        finally:
            bar.close()
        return [done[k] for k in keys]
    finally:
        if store is not None:
            store.close()


def _bar(total: int, initial: int, desc: str, enabled: bool):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="task", file=sys.stderr, disable=not enabled,
                dynamic_ncols=True, smoothing=0.1)


def _run_pool(fn, todo, workers: int, finish) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                             initializer=_pool_init) as pool:
        futs = {pool.submit(_call, fn, spec, k, sha): k for spec, k, sha in todo}
        pending = set(futs)
        while pending:
            # FIRST_COMPLETED, not FIRST_EXCEPTION (which waits for all when none fails): each record is kept
            # (and appended to the sidecar) as soon as its task ends, so a killed run loses only the running ones
            fin, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(fin, key=lambda f: futs[f]):
                if f.exception() is not None:
                    for p in pending:
                        p.cancel()
                    raise f.exception()
                finish(f.result())


def _run_ray(fn, todo, workers: int, address: str | None, finish) -> None:
    from lidarnav._procs import ray_session

    with ray_session(workers, address, _THREAD_ENV) as ray:
        remote = ray.remote(num_cpus=1, max_retries=1)(_call)
        refs = {remote.remote(fn, spec, k, sha): k for spec, k, sha in todo}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            finish(ray.get(ready[0]))
