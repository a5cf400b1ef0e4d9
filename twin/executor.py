"""Pluggable executors for studies that run many independent simulations.

Every executor has the same small interface::

    results = executor.map(fn, [(a1, b1), (a2, b2), ...])   # = [fn(a1, b1), fn(a2, b2), ...]

`map` calls `fn(*args)` once per argument tuple and returns the results as a list **in the order of
the arguments**, whatever the order in which the tasks finished. `fn` must be a module-level function
(it is pickled by reference) and a pure function of its arguments: anything random takes its seed as
an argument. Then the numbers do not depend on the executor, the number of workers or the chunking.

* :class:`SerialExecutor`: in this process, one task after the other (the default for the fast
  backward model, where starting processes costs more than it saves).
* :class:`LocalExecutor`: a `concurrent.futures.ProcessPoolExecutor` on this machine, by default
  with one process per core (`os.cpu_count()`), a tqdm progress bar on stderr (shown when stderr is a
  terminal), and in-process execution when there is a single task or a single worker.
* :class:`DaskExecutor`: the workers of a `dask.distributed` scheduler. Dask is imported only here
  and only when this executor is made (optional extra: ``pip install '.[dask]'``). An address that
  cannot be reached gives one :class:`~twin.errors.TwinInputError` line within the timeout.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import socket
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any, Iterator, Protocol
from urllib.parse import urlsplit

from twin.errors import TwinInputError, param

__all__ = ["DaskExecutor", "Executor", "LocalExecutor", "SerialExecutor", "make_executor"]

DASK_INSTALL_HINT = "pip install '.[dask]'  (or: pip install 'dask[distributed]')"


class Executor(Protocol):
    """What the studies need from an executor."""

    n_workers: int

    def map(self, fn: Callable[..., Any], iterable_of_args: Iterable[Sequence[Any]]) -> list[Any]:
        """`[fn(*args) for args in iterable_of_args]`, possibly in parallel, in argument order."""
        ...  # pragma: no cover - protocol

    def close(self) -> None:
        """Release workers and connections."""
        ...  # pragma: no cover - protocol


class _Base:
    """Context-manager support shared by the executors."""

    n_workers: int = 1

    def close(self) -> None:
        """Nothing to release by default."""

    def __enter__(self) -> _Base:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _run_serial(fn: Callable[..., Any], tasks: list[tuple[Any, ...]]) -> list[Any]:
    return [fn(*args) for args in tasks]


class SerialExecutor(_Base):
    """Runs every task in this process, in order."""

    n_workers = 1

    def map(self, fn: Callable[..., Any], iterable_of_args: Iterable[Sequence[Any]]) -> list[Any]:
        """`[fn(*args) for args in iterable_of_args]`."""
        return _run_serial(fn, [tuple(a) for a in iterable_of_args])

    def __repr__(self) -> str:
        return "SerialExecutor()"


def _progress(total: int, desc: str, disable: bool | None):  # noqa: ANN202 - tqdm object
    from twin.progress import progress_bar

    return progress_bar(total=total, desc=desc, unit="run", disable=disable, leave=False)


def _mp_context() -> multiprocessing.context.BaseContext:
    """fork while this process runs no other thread (the workers start at once, with the parent's modules
    and caches: a forward run is about 1 s, so a fresh worker's import and first compile would otherwise
    weigh on every short sweep); forkserver where threads run (fork is unsafe then), else spawn."""
    import threading

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        # the server imports the heavy modules once; every worker forks from it with them loaded
        ctx.set_forkserver_preload(["numpy", "mujoco", "twin.forward", "twin.forward.sim", "twin.backward",
                                    "twin.studies"])
        return ctx
    return multiprocessing.get_context("spawn")


class LocalExecutor(_Base):
    """A process pool on this machine.

    Args:
        max_workers: number of processes; None = every core (`os.cpu_count()`).
        progress: show a tqdm bar on stderr; None = only when stderr is a terminal.
        desc: label of the progress bar.

    Raises:
        TwinInputError: `max_workers` < 1.
    """

    def __init__(self, max_workers: int | None = None, progress: bool | None = None, desc: str = "runs") -> None:
        if max_workers is not None and int(max_workers) < 1:
            raise TwinInputError(f"{param('max_workers')} must be at least 1, got {max_workers}")
        self.n_workers = int(max_workers) if max_workers is not None else (os.cpu_count() or 1)
        self._disable = None if progress is None else not progress
        self._desc = desc

    def map(self, fn: Callable[..., Any], iterable_of_args: Iterable[Sequence[Any]]) -> list[Any]:
        """Run the tasks in the pool (in this process for one task or one worker); keep their order."""
        tasks = [tuple(a) for a in iterable_of_args]
        if len(tasks) <= 1 or self.n_workers == 1:
            with _progress(len(tasks), self._desc, self._disable) as bar:
                out = []
                for args in tasks:
                    out.append(fn(*args))
                    bar.update(1)
                return out
        results: list[Any] = [None] * len(tasks)
        n = min(self.n_workers, len(tasks))
        with ProcessPoolExecutor(max_workers=n, mp_context=_mp_context()) as pool, \
                _progress(len(tasks), self._desc, self._disable) as bar:
            futures = {pool.submit(fn, *args): k for k, args in enumerate(tasks)}
            try:
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update(1)
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
        return results

    def __repr__(self) -> str:
        return f"LocalExecutor(max_workers={self.n_workers})"


@contextmanager
def _quiet_dask_logs() -> Iterator[None]:
    """Silence distributed's own log handlers while connecting (the CLI prints one line itself)."""
    names = ("distributed", "distributed.client", "distributed.comm", "distributed.core", "tornado")
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, lvl in zip(loggers, levels):
            lg.setLevel(lvl)


def _probe_tcp(address: str, timeout_s: float) -> None:
    """Fail fast (within `timeout_s`) when a tcp:// scheduler address does not accept connections."""
    text = address if "://" in address else f"tcp://{address}"
    parts = urlsplit(text)
    if parts.scheme not in ("tcp", "tls"):
        return  # other comms (inproc, ucx, ws): leave it to dask
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        raise TwinInputError(f"{param('address')}: malformed scheduler address {address!r} (expected tcp://HOST:PORT)") from None
    if not host or port is None:
        raise TwinInputError(f"{param('address')}: malformed scheduler address {address!r} (expected tcp://HOST:PORT)")
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise TwinInputError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s ({why})") from None


class DaskExecutor(_Base):
    """The workers of a running `dask.distributed` scheduler.

    Args:
        address: scheduler address, e.g. ``tcp://10.0.0.5:8786`` (or a `LocalCluster`'s
            `scheduler_address`).
        timeout_s: how long to try to connect, s.
        progress: tqdm bar on stderr; None = only when stderr is a terminal.
        desc: label of the progress bar.

    Raises:
        TwinInputError: dask is not installed, the address is malformed, or no scheduler answers
            there within `timeout_s`.
    """

    def __init__(self, address: str, timeout_s: float = 10.0, progress: bool | None = None,
                 desc: str = "runs") -> None:
        if not (timeout_s > 0):
            raise TwinInputError(f"{param('timeout_s')} must be > 0 s, got {timeout_s!r}")
        try:
            from dask.distributed import Client
        except ImportError:
            raise TwinInputError(f"the Dask executor needs dask.distributed, which is not installed: "
                                 f"{DASK_INSTALL_HINT}") from None
        self.address = str(address)
        self.timeout_s = float(timeout_s)
        self._disable = None if progress is None else not progress
        self._desc = desc
        _probe_tcp(self.address, self.timeout_s)

        class _QuietClient(Client):  # a failed constructor must not print a traceback when collected
            def __del__(self) -> None:
                try:
                    super().__del__()
                except BaseException:  # noqa: BLE001 - best effort at interpreter teardown
                    pass

        with _quiet_dask_logs():
            try:
                self._client = _QuietClient(self.address, timeout=self.timeout_s, set_as_default=False)
            except Exception as exc:  # noqa: BLE001 - any failure to connect is the user's address
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise TwinInputError(f"cannot connect to the Dask scheduler at {self.address} within "
                                     f"{self.timeout_s:g} s: {first}") from None
        try:
            info = self._client.scheduler_info()
            self.n_workers = max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))
        except Exception:  # noqa: BLE001 - the count only sizes the chunks
            self.n_workers = 1

    def map(self, fn: Callable[..., Any], iterable_of_args: Iterable[Sequence[Any]]) -> list[Any]:
        """Submit every task to the cluster and gather the results in argument order."""
        from dask.distributed import as_completed as dask_as_completed

        tasks = [tuple(a) for a in iterable_of_args]
        if not tasks:
            return []
        futures = [self._client.submit(fn, *args, pure=False) for args in tasks]
        index = {f.key: k for k, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        try:
            with _progress(len(tasks), self._desc, self._disable) as bar:
                for fut in dask_as_completed(futures, loop=self._client.loop):
                    results[index[fut.key]] = fut.result()
                    bar.update(1)
        except BaseException:
            self._client.cancel(futures)
            raise
        return results

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        client = getattr(self, "_client", None)
        if client is not None:
            with _quiet_dask_logs():
                try:
                    client.close(timeout=self.timeout_s)
                except Exception:  # noqa: BLE001 - closing is best effort
                    pass
            self._client = None

    def __repr__(self) -> str:
        return f"DaskExecutor({self.address!r}, timeout_s={self.timeout_s:g})"


def make_executor(dask_address: str | None = None, workers: int | None = None, default: str = "serial",
                  timeout_s: float = 10.0, desc: str = "runs") -> _Base:
    """The executor the command line asks for.

    Args:
        dask_address: `--dask ADDRESS`: use that scheduler.
        workers: `--workers N`: a local pool of N processes.
        default: what to use when neither is given: 'serial' or 'local' (every core).
        timeout_s: connection timeout for Dask, s.
        desc: progress-bar label.

    Raises:
        TwinInputError: both `dask_address` and `workers` given, or an executor cannot be made.
    """
    if dask_address and workers is not None:
        raise TwinInputError(f"{param('dask_address')} and {param('workers')} exclude each other (the Dask cluster has its own workers)")
    if dask_address:
        return DaskExecutor(dask_address, timeout_s=timeout_s, desc=desc)
    if workers is not None:
        return LocalExecutor(workers, desc=desc)
    return LocalExecutor(desc=desc) if default == "local" else SerialExecutor()
