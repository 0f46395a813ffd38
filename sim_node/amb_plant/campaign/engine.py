"""The execution engine: dask.distributed, on a LocalCluster or on a cluster the user runs.

    with Engine(workers=2) as engine:                       # LocalCluster, 2 single-threaded workers
    with Engine(scheduler="tcp://10.0.0.5:8786") as engine: # `dask scheduler` + `dask worker`s
        for task, outcome in engine.run(tasks):              # in completion order
            ...

Nothing else differs between the two. A LocalCluster binds to 127.0.0.1 only (scheduler,
workers and dashboard); its workers are processes under nannies with one thread each (the model
is single-threaded numba code), so a killed worker is restarted and the scheduler runs its task
again elsewhere (dask's ``allowed-failures``, 3). Every worker warms up once when it joins
(:class:`WarmUp`: the compiled model loaded from numba's cache), so tasks start warm.

Each task is submitted under its content-hash key (:attr:`~amb_plant.campaign.task.DropTask.key`):
dask runs a key once however often it is asked for, and the driver receives one outcome per key.
"""
from __future__ import annotations

import logging
import os
import traceback

from distributed import Client, LocalCluster, as_completed
from distributed.comm import parse_address, parse_host_port
from distributed.comm.registry import get_backend
from distributed.diagnostics.plugin import WorkerPlugin

from amb_params import load_parameters

from ..streamed_drop import Duration, run_streamed_drop
from .task import code_version, run_task


class EngineError(RuntimeError):
    """The engine could not be started or reached (message says which and why)."""


#: address schemes whose location is host:port (dask's inproc and ucx are not for a user's cluster)
_HOST_PORT_SCHEMES = ("tcp", "tls", "ws", "wss")


def scheduler_address_error(address: str) -> str | None:
    """Why ``address`` is no dask scheduler address (``tcp://host:port``), or None. Checked before a
    client is made: a client made with a malformed address prints a traceback when it is collected."""
    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme not in _HOST_PORT_SCHEMES:
            raise ValueError(f"scheme {scheme!r}: accepted {', '.join(_HOST_PORT_SCHEMES)}")
        _, port = parse_host_port(location)
        if not 1 <= int(port) <= 65535:
            raise ValueError(f"port {port}: accepted 1 .. 65535")
    except (ValueError, TypeError) as exc:
        return f"--scheduler {address!r} is not a scheduler address (accepted tcp://HOST:PORT): {exc}"
    return None


class WarmUp(WorkerPlugin):
    """Loads the compiled model in every worker before its first task (numba cache; a cold
    cache compiles here once, ~1 min, instead of inside the first drop)."""

    name = "amb-plant-warm-up"

    def setup(self, worker):
        warm_up()


def warm_up() -> None:
    """Run a 1 ms drop: loads every compiled function a drop uses (the compiled levitation loop,
    stepper, batch outputs, laws) from numba's cache, and computes the code version once."""
    run_streamed_drop(load_parameters(), "ddcb", 0, Duration(after_drop_s=1e-3))
    code_version()


class Engine:
    """A dask client on a LocalCluster (``workers``, default one per core) or on ``scheduler``.

    ``connect_timeout`` bounds the wait for a scheduler that does not answer (EngineError).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, connect_timeout: float = 10.0):
        if workers is not None and scheduler is not None:
            raise ValueError("give workers or scheduler, not both")
        self.workers = workers
        self.scheduler = scheduler
        self.connect_timeout = connect_timeout
        self.cluster = None
        self.client = None

    def __enter__(self) -> "Engine":
        if self.scheduler:
            why = scheduler_address_error(self.scheduler)
            if why:
                raise EngineError(why)
        try:
            if self.scheduler:
                self.client = Client(self.scheduler, timeout=self.connect_timeout, set_as_default=False)
            else:
                n = self.workers or os.cpu_count() or 1
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
                self.client = Client(self.cluster, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            self.close()
            where = f"the dask scheduler at {self.scheduler}" if self.scheduler else "a LocalCluster"
            raise EngineError(f"cannot reach {where} within {self.connect_timeout:g} s: {exc}") from None
        self.client.register_plugin(WarmUp())
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    @property
    def dashboard_link(self) -> str | None:
        try:
            return self.client.dashboard_link
        except (AttributeError, KeyError):
            return None

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def processing(self) -> list[str]:
        """Keys the workers are running or hold queued now."""
        return sorted({k for keys in self.client.processing().values() for k in keys})

    def worker_addresses(self) -> list[str]:
        return sorted(self.client.scheduler_info(n_workers=-1)["workers"])

    def run(self, tasks, function=run_task, workers=None):
        """Submit every task under its key; yield ``(task, outcome)`` as they finish. ``outcome``
        is the function's return value, or a :class:`TaskFailure`. ``workers``: addresses the
        tasks are restricted to (default: any worker)."""
        by_key = {}
        futures = []
        for task in tasks:
            if task.key in by_key:
                continue
            by_key[task.key] = task
            futures.append(self.client.submit(function, task, key=task.key, pure=False, workers=workers))
        pending = as_completed(futures, loop=self.client.loop, with_results=True, raise_errors=False)
        try:
            for future, outcome in pending:
                task = by_key[future.key]
                if future.status == "error":
                    outcome = TaskFailure(outcome, future.traceback())
                yield task, outcome
                future.release()
        finally:
            for f in futures:
                if not f.done():
                    f.cancel()


class TaskFailure:
    """A task that raised: the exception and its traceback text."""

    def __init__(self, exc, tb):
        self.exc = exc
        self.text = "".join(traceback.format_exception(type(exc), exc, tb)) if tb is not None else repr(exc)

    def __str__(self):
        return f"{type(self.exc).__name__}: {self.exc}"
