"""Where the runs run: a local process pool or a dask.distributed cluster, and :func:`drive`,
which submits the tasks and collects their rows (retrying a run whose worker died, once).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from pathlib import Path

from ..core.errors import ParameterError
from .runs import RunTask, base_row, execute, worker_init

__all__ = ["PoolBackend", "DaskBackend", "drive"]


class PoolBackend:
    """A local process pool (forkserver where there is one, else spawn: never fork a process with FMUs)."""

    breaks = True

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp

        self.workers = workers
        methods = mp.get_all_start_methods()
        self._ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        if "forkserver" in methods:
            self._ctx.set_forkserver_preload(["ptac_cosim.campaign.runs", "ptac_cosim.engines.simulation"])
        self._pool = None
        self.start()

    def describe(self) -> str:
        return f"a local process pool of {self.workers} worker{'s' * (self.workers != 1)}"

    def start(self) -> None:
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx, initializer=worker_init)

    def submit(self, task: RunTask):
        return self._pool.submit(execute, task)

    def wait(self, futures) -> set:
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(futures, return_when=FIRST_COMPLETED).done

    @staticmethod
    def is_break(exc: BaseException) -> bool:
        from concurrent.futures.process import BrokenProcessPool

        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self.start()

    def stop(self, futures) -> None:
        """Interrupted: cancel what has not started, let the running runs finish."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self._pool.shutdown(wait=True)


class DaskBackend:
    """dask.distributed: a scheduler's address, or ``local`` for a LocalCluster of this machine."""

    breaks = False

    def __init__(self, scheduler: str, workers: int, timeout: float) -> None:
        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ParameterError(
                "--scheduler", scheduler, "needs dask.distributed: pip install 'ptac-cosim[dask]'"
            ) from None
        import logging

        self.cluster = None
        if scheduler == "local":
            with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
                self.cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                )
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout=timeout)
            except Exception as exc:  # noqa: BLE001 - unreachable, refused, malformed address
                raise ParameterError("--scheduler", scheduler, f"no dask scheduler reachable there ({exc})") from None
        self.address = scheduler
        self.workers = sum(self.client.nthreads().values()) or 1
        self._blobs: dict = {}

    def describe(self) -> str:
        where = "a dask LocalCluster" if self.cluster is not None else f"the dask scheduler {self.address}"
        return f"{where} of {self.workers} worker thread{'s' * (self.workers != 1)}"

    def submit(self, task: RunTask):
        """Submit a run; its FMU pair travels to the workers (scattered once per pair)."""
        blobs = self._blobs.get(task.fmu_key)
        if blobs is None:
            data = {p: Path(p).read_bytes() for p in task.fmus}
            blobs = self._blobs[task.fmu_key] = self.client.scatter(data, broadcast=True)
        return self.client.submit(execute, task, blobs, pure=False, retries=1)

    def wait(self, futures) -> set:
        from dask.distributed import wait

        return set(wait(list(futures), return_when="FIRST_COMPLETED").done)

    @staticmethod
    def is_break(exc: BaseException) -> bool:
        return False

    def stop(self, futures) -> None:
        self.client.cancel(list(futures))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _lost_row(task: RunTask, status: str, error: str) -> dict:
    return {**base_row(task), "status": status, "met": False, "error": error}


def drive(backend, tasks: deque, on_row: Callable[[dict], None]) -> None:
    """Submit the tasks (a window of 2 per worker), collect rows as runs finish.

    A broken process pool (a worker died) is recreated and the runs that were in flight are
    re-run one at a time: the one whose worker dies again is the culprit, given up as
    ``killed`` (each run is retried once); the others finish.
    """
    window = 2 * backend.workers
    inflight: dict = {}
    suspects: deque = deque()
    isolating = False

    def submit(queue: deque) -> bool:
        task = queue.popleft()
        try:
            inflight[backend.submit(task)] = task
            return True
        except Exception as exc:  # a pool that broke since the last wait: its futures tell the rest
            if not backend.is_break(exc):
                raise
            queue.appendleft(task)
            if not inflight:  # a worker died idle: nothing in flight will report it
                backend.restart()
            return False

    try:
        while tasks or inflight or suspects:
            if isolating and not inflight:
                if suspects:
                    submit(suspects)
                else:
                    isolating = False
            if not isolating:
                while tasks and len(inflight) < window and submit(tasks):
                    pass
            if not inflight:
                continue
            broken: list[RunTask] = []
            for fut in backend.wait(inflight):
                task = inflight.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost run is a row
                    if backend.is_break(exc):
                        broken.append(task)
                        continue
                    status = "killed" if type(exc).__name__ == "KilledWorker" else "error"
                    row = _lost_row(task, status, f"{type(exc).__name__}: {exc}")
                on_row(row)
            if not broken:
                continue
            backend.restart()  # waits for the old pool: every future in flight is settled now
            for fut, task in list(inflight.items()):  # the whole pool is gone: every run in flight with it
                inflight.pop(fut)
                if not fut.cancelled() and fut.exception() is None:
                    on_row(fut.result())
                else:
                    broken.append(task)
            if isolating:  # it ran alone: its worker died twice
                culprit = broken[0]
                on_row(_lost_row(culprit, "killed", "the worker process died running it, twice (BrokenProcessPool)"))
                suspects.extend(broken[1:])
            else:
                isolating = True
                suspects.extend(sorted(broken, key=lambda t: t.run))
    except KeyboardInterrupt:
        backend.stop(inflight)
        for fut in inflight:  # what finished while stopping is kept
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                on_row(fut.result())
        raise
