"""Run benchmark tasks over local processes (default) or a Ray cluster.

A task is a module-level function ``task(config, root) -> dict``: a pure function of its
JSON-like ``config`` and of the input files it names under the results folder ``root``
(recorded trajectories), with every random draw seeded from the config. It must not
write files. Because of that the backend cannot change a result: ``--jobs 1`` runs the
tasks in this process, ``--jobs N`` over N local processes, ``--backend ray`` on Ray, and
all give the same results bit for bit. Results are yielded as tasks finish, so the caller
can store each at once.

With ``--backend ray`` an existing cluster is joined with ``address`` (``ray://...`` or
``auto``); its workers must be able to import this package and read ``root`` (a shared
folder). Without ``address`` a local Ray instance with ``jobs`` CPUs is started and shut
down afterwards; a Ray session already started by the caller is used as it is.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

__all__ = ["BACKENDS", "Task", "TaskError", "run_tasks"]

Task = Callable[[dict[str, Any], str], dict[str, Any]]
BACKENDS = ("local", "ray")


class TaskError(RuntimeError):
    """A task raised; ``index`` and ``config`` name the run that failed."""

    def __init__(self, index: int, config: Mapping[str, Any], cause: BaseException) -> None:
        super().__init__(f"task {index} failed on config {dict(config)}: {cause!r}")
        self.index = index
        self.config = dict(config)


def run_tasks(
    task: Task,
    configs: Sequence[Mapping[str, Any]],
    root: str | Path,
    *,
    jobs: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Yield ``(index, task(configs[index], root))`` for every config, as each finishes."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if int(jobs) < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs!r}")
    if address is not None and backend != "ray":
        raise ValueError("address is only used with backend='ray'")
    configs = [dict(c) for c in configs]
    root = str(root)
    if not configs:
        return
    if backend == "ray":
        yield from _run_ray(task, configs, root, int(jobs), address)
    elif int(jobs) == 1 or len(configs) == 1:
        for i, config in enumerate(configs):
            yield i, _call(task, i, config, root)
    else:
        yield from _run_processes(task, configs, root, min(int(jobs), len(configs)))


def _call(task: Task, index: int, config: dict[str, Any], root: str) -> dict[str, Any]:
    try:
        return task(config, root)
    except Exception as exc:
        raise TaskError(index, config, exc) from exc


PARENT_POLL_S = 1.0
"""How often a worker process checks that the sweep's process still exists [s]."""


def _exit_with_parent(parent_pid: int) -> None:
    """Worker initializer: leave when the sweep's process is gone (killed, not shut down),
    so that no orphaned worker keeps a core busy."""

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            try:
                os.kill(parent_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # exists, owned by someone else: not ours to judge
                pass

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _run_processes(
    task: Task, configs: list[dict[str, Any]], root: str, jobs: int
) -> Iterator[tuple[int, dict[str, Any]]]:
    # forkserver: safe when the parent holds threads (numba, Ray), cheaper than spawn.
    context = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        pending: dict[Future[dict[str, Any]], int] = {
            pool.submit(task, config, root): i for i, config in enumerate(configs)
        }
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    i = pending.pop(future)
                    exc = future.exception()
                    if exc is not None:
                        raise TaskError(i, configs[i], exc) from exc
                    yield i, future.result()
        finally:
            for future in pending:
                future.cancel()


def _run_ray(
    task: Task, configs: list[dict[str, Any]], root: str, jobs: int, address: str | None
) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise ValueError(
            "backend 'ray' needs Ray: pip install 'corridor-env[ray]'"
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(task)
        pending = {remote.remote(config, root): i for i, config in enumerate(configs)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    for other in pending:
                        ray.cancel(other)
                    raise TaskError(i, configs[i], exc) from exc
                yield i, result
    finally:
        if started_here:
            ray.shutdown()
