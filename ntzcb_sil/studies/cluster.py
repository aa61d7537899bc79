"""Sweep points on a Dask distributed cluster (``ntzcb-sil sweep|paper ... --scheduler ADDRESS``).

Users start the cluster with Dask's own commands on hosts that have the project installed (``dask scheduler``
on one, ``OPENBLAS_NUM_THREADS=1 dask worker ADDRESS --nthreads 1`` on each, see the README's "Scaling out"),
or pass ``--scheduler local`` for a :class:`distributed.LocalCluster` of ``--jobs`` single-threaded worker
processes on this machine. ``ADDRESS`` is ``tcp://HOST:PORT`` or a scheduler file (``--scheduler-file``).
Nothing here is imported, and no Dask process starts, without ``--scheduler``.

* **Same rows.** Each point is one Dask task running :func:`ntzcb_sil.studies.point.evaluate` on a worker
  (the same function the local pool runs): the measured columns are bit-identical to a local sweep's. The
  row comes back to this process, which appends it to the results table as it arrives (the table lives
  here, so an interrupted sweep resumes as a local one does).
* **Files.** A worker that sees the sweep's output directory (same host, or a shared file system: it finds
  this run's token in ``OUT/.cluster-token``) writes ``points/ID.json`` (and ``.npz``) there; any other
  worker writes them to its scratch directory (``$TMPDIR/ntzcb-sil-worker/TOKEN``) and ships them back
  with the row. ROS-path bags and logs of such a worker stay in its scratch directory.
* **Faults.** A worker that dies loses no point: the scheduler re-runs its tasks on other workers. A point
  whose task was running on ``distributed.scheduler.allowed-failures + 1`` (default 4) workers that died is
  given up by the scheduler (``KilledWorker``): it becomes a ``failed`` row with that reason, and a re-run
  tries it again. A scheduler that goes away raises :class:`~ntzcb_sil.studies.executor.ExecutorLost`:
  the sweep stops with that message, the rows delivered so far are in the table, and the same command
  resumes.
* **ROS path.** Each point runs its graph (``ntzcb-sil run``) on the worker's host, with DDS discovery kept
  on that host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the worker's environment says otherwise),
  on a ROS domain reserved on that host (:mod:`ntzcb_sil.run.domains`: no other run there uses it) and a
  loop core no other point there holds (:func:`loop_core`).
"""

from __future__ import annotations

import collections
import contextlib
import fcntl
import logging
import math
import os
import secrets
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ntzcb_sil.run import domains
from ntzcb_sil.studies import point
from ntzcb_sil.studies.executor import ExecutorLost

if TYPE_CHECKING:
    from distributed import Client, Future, LocalCluster

    from ntzcb_sil.studies.sweep import Sweep
    from ntzcb_sim_node.core.config import Value

T = TypeVar("T")
R = TypeVar("R")
TOKEN_FILE = ".cluster-token"
IN_USE_S = 60.0  # [s] a worker that delivered a row this recently is "in use" (progress bar)
FETCH_ATTEMPTS = 3  # tries to fetch one finished point's row from the cluster
FETCH_TIMEOUT_S = 60.0  # [s] per try
FETCH_TRIES = 2  # a point whose row cannot be fetched is computed again this many times in all, then failed


class _Unfetched(Exception):
    """A finished task whose result could not be fetched (the reason in the message)."""


# ------------------------------------------------------------------------------------ on the worker


def reserve_domain(base: int | None) -> domains.Domain:
    """A ROS domain for one point, held exclusively on this host (:mod:`ntzcb_sil.run.domains`, the lock every
    run on the host honours): a free id of the pool, or with ``--ros-domain-base`` the first free of
    ``base``, ``base + 1``, ... up to 101 (the local pool's per-slot scheme, made host-wide)."""
    if base is None:
        return domains.reserve_free()
    for d in range(domains.parse_domain(base, "--ros-domain-base"), domains.VALID.stop):
        got = None if d in domains.domains_in_use() else domains.reserve_id(d)
        if got is not None:
            return got
    raise domains.DomainError(f"no free ROS domain in {base}..{domains.VALID.stop - 1} on {socket.gethostname()}")


@contextlib.contextmanager
def loop_core() -> Iterator[int]:
    """A core for one ROS point's plant and controller (``NTZCB_LOOP_CPU``), not given to another point
    on this host while it runs: slot i (the first free, by an exclusive ``flock`` on
    ``$TMPDIR/ntzcb-sil-cores/slot-I.lock``) takes the i-th core from the last one down, as the local pool's
    slots do."""
    cpus = sorted(os.sched_getaffinity(0))
    lock_dir = Path(tempfile.gettempdir()) / "ntzcb-sil-cores"
    lock_dir.mkdir(parents=True, exist_ok=True)
    slot = 0
    while True:
        fd = os.open(lock_dir / f"slot-{slot}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            os.close(fd)
            slot += 1
    try:
        yield cpus[-1 - slot % len(cpus)]
    finally:
        os.close(fd)  # releases the slot


def _shares(out: str, token: str) -> bool:
    try:
        return (Path(out) / TOKEN_FILE).read_text() == token
    except OSError:
        return False


def scratch_dir(token: str) -> Path:
    return Path(tempfile.gettempdir()) / "ntzcb-sil-worker" / token


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):  # not inside a Dask worker (a direct call)
        return f"{socket.gethostname()}:{os.getpid()}"


def run_point(task: point.PointTask, token: str, domain_base: int | None) -> dict[str, Any]:
    """One point on a worker: :func:`ntzcb_sil.studies.point.evaluate`, in the sweep's output directory if
    this host sees it, else in a scratch directory whose point files travel back in the row (``_files``)."""
    if task.path == "batch":
        _warm_once()
    shared = _shares(task.out, token)
    t = task if shared else replace(task, out=str(scratch_dir(token)))
    if t.path == "ros":
        with reserve_domain(domain_base) as domain, loop_core() as cpu:
            row = point.evaluate(replace(t, domain=domain.id, loop_cpu=cpu))
    else:
        row = point.evaluate(t)
    row["_worker"] = _worker_name()
    row["_blas"] = blas_threads()
    if not shared:
        files: dict[str, bytes] = {}
        for suffix in (".json", ".npz"):
            f = Path(t.out) / "points" / f"{t.point}{suffix}"
            if f.exists():
                files[f"points/{f.name}"] = f.read_bytes()
                f.unlink()
        row["_files"] = files
    return row


def store_files(out: Path, row: dict[str, Any]) -> None:
    """Write the point files a worker shipped with ``row`` into ``out`` (each atomically)."""
    for rel, data in row.pop("_files", {}).items():
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f"{dest.name}.tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, dest)


def blas_threads() -> str:
    return os.environ.get("OPENBLAS_NUM_THREADS", "")


_warmed = {"done": False}


def _warm_once() -> None:
    """Load the compiled plant kernel once per worker process, before its first point (outside the point's
    timing, as the local pool's initializer does)."""
    if not _warmed["done"]:
        from ntzcb_sil.studies.sweep import _warm  # the local pool's worker initializer

        _warm()
        _warmed["done"] = True


# ------------------------------------------------------------------------------------ on the client


def failed_row(pid: str, error: BaseException | str) -> dict[str, Any]:
    """The row of a point whose task the cluster gave up on (e.g. ``KilledWorker``)."""
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {"point": pid, "status": "failed", "error": text.replace("\n", " ")[:500], "wall_s": math.nan}


def _killed_text(exc: BaseException) -> str:
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        return (f"KilledWorker: every worker that ran this point died ({exc.allowed_failures + 1} of them, "
                f"the last {exc.last_worker.address}); see the worker logs")
    if isinstance(exc, ModuleNotFoundError):
        return f"{type(exc).__name__}: {exc} (is the project installed on every worker host?)"
    return f"{type(exc).__name__}: {exc}"


class DaskExecutor:
    """Sweep points as Dask tasks on the scheduler at ``address`` (``local``: a LocalCluster of ``jobs``
    single-threaded workers). Connects on first use; :meth:`close` (or ``with``) disconnects."""

    def __init__(self, address: str, jobs: int = 1, domain_base: int | None = None, timeout: float = 600.0,
                 connect_timeout: float = 10.0) -> None:
        self.address = address
        self.jobs = max(1, jobs)
        self.domain_base = domain_base
        self.timeout = timeout
        self.connect_timeout = connect_timeout
        self._client: Client | None = None
        self._cluster: LocalCluster | None = None
        self._warned: set[str] = set()
        self._recent: collections.deque[tuple[float, str]] = collections.deque()
        self._lost = False

    # -- connection
    @property
    def client(self) -> Client:
        if self._client is None:
            self._client = self._connect()
        return self._client

    def _connect(self) -> Client:
        from distributed import Client, LocalCluster

        from ntzcb_sil.studies.sweep import single_threaded_blas
        from ntzcb_sim_node.core.config import ConfigError

        if self.address == "local":
            with single_threaded_blas():  # the worker processes inherit the environment
                self._cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                             host="127.0.0.1", dashboard_address=None)
            client = Client(self._cluster)
        else:
            try:
                if Path(self.address).is_file():
                    client = Client(scheduler_file=self.address, timeout=self.connect_timeout)
                else:
                    client = Client(self.address, timeout=self.connect_timeout)
            except (OSError, ValueError, TypeError) as e:
                raise ConfigError("--scheduler", self.address, f"a reachable Dask scheduler address "
                                  f"(tcp://HOST:PORT) or scheduler file; {type(e).__name__}: {e}", "sweep") from None
        return client

    def close(self) -> None:
        if self._lost:  # the sweep said what happened: not the client's reconnect traceback too
            logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
        with contextlib.suppress(Exception):
            if self._client is not None:
                self._client.close(timeout=5)
        with contextlib.suppress(Exception):
            if self._cluster is not None:
                self._cluster.close(timeout=10)
        self._client = self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def map(self, fn: Callable[[T], R], items: list[T]) -> list[R]:
        """``fn`` of every item, each a Dask task (not a sweep point: e.g. the catch study's cases), the results
        in the order of ``items``. A task that raised re-raises here; a lost scheduler is :class:`ExecutorLost`."""
        try:
            futures = self.client.map(fn, items, pure=False)
            return list(self.client.gather(futures))
        except (OSError, TimeoutError) as e:
            self._lost = True
            raise ExecutorLost(self._lost_text(f"{type(e).__name__}: {e}")) from None

    # -- PointExecutor
    def describe(self) -> str:
        where = "a local Dask cluster" if self.address == "local" else f"the Dask scheduler {self.address}"
        return f"{where} ({self.in_use()})"

    def in_use(self) -> str:
        """The workers that delivered a row in the last :data:`IN_USE_S` seconds (no call to the cluster:
        the progress bar never waits on it); before the first row, the workers connected."""
        now = time.monotonic()
        while self._recent and now - self._recent[0][0] > IN_USE_S:
            self._recent.popleft()
        if self._recent:
            return f"{len({w for _, w in self._recent})} workers"
        return f"{self._connected()} workers connected"

    def _connected(self) -> str:
        c = self.client
        if c.status != "running":
            return f"0 (scheduler {c.status})"
        try:
            return str(c.scheduler_info(n_workers=0).get("n_workers", "?"))
        except Exception:  # progress only
            return "?"

    def rows(self, sw: Sweep, todo: list[dict[str, Value]]) -> Iterator[dict[str, Any]]:
        from distributed import as_completed

        from ntzcb_sil.studies.sweep import point_id

        if not todo:
            return
        c = self.client
        token = secrets.token_hex(8)
        (sw.out_dir / TOKEN_FILE).write_text(token)
        if self._connected() == "0":
            print(f"no worker connected to {self.address} yet: the points wait for one "
                  "(start `dask worker ADDRESS --nthreads 1`)", file=sys.stderr)
        tasks = {point_id(p): sw.task(p, timeout=self.timeout) for p in todo}
        tries = dict.fromkeys(tasks, 0)
        pid_of: dict[object, str] = {}

        def submit(pid: str) -> Future:
            tries[pid] += 1
            f = c.submit(run_point, tasks[pid], token, self.domain_base, key=f"ntzcb-point-{pid}-{token}-{tries[pid]}",
                         pure=False)
            pid_of[f.key] = pid
            return f

        futs = {pid: submit(pid) for pid in tasks}
        # with_results=False: the iterator only waits for each task's state; the result is fetched below,
        # where a failed fetch is seen (inside as_completed it would leave the sweep waiting forever)
        ac = as_completed(list(futs.values()))
        try:
            for fut in ac:
                pid = pid_of[fut.key]
                if fut.status == "cancelled" or c.status != "running":
                    why = self._cancel_reason(fut)
                    if c.status != "running" or why == "scheduler-connection-lost":
                        raise ExecutorLost(self._lost_text(why or c.status))
                    row = failed_row(pid, f"cancelled on the cluster ({why})")
                elif fut.status == "error":
                    row = failed_row(pid, self._error_text(fut))
                else:
                    try:
                        row = self._fetch(fut)
                    except _Unfetched as e:
                        if tries[pid] < FETCH_TRIES:  # computed but not fetched: compute it again
                            futs[pid] = submit(pid)
                            ac.add(futs[pid])
                            continue
                        row = failed_row(pid, f"the cluster ran this point but its result could not be fetched: {e}")
                    store_files(sw.out_dir, row)
                    self._note_worker(row)
                del futs[pid]
                yield row
        finally:
            if futs:
                with contextlib.suppress(Exception):
                    if c.status == "running":
                        c.cancel(list(futs.values()))

    def _fetch(self, fut: Future) -> dict[str, Any]:
        """The row of a finished task: a few attempts, then :class:`_Unfetched` (or :class:`ExecutorLost`)."""
        err: BaseException | None = None
        for attempt in range(FETCH_ATTEMPTS):
            try:
                res = fut.result(timeout=FETCH_TIMEOUT_S)
            except Exception as e:  # a lost comm, a timeout, a worker gone with the result, ...
                if self.client.status != "running":
                    raise ExecutorLost(self._lost_text(self.client.status)) from None
                err = e
                time.sleep(0.2 * (attempt + 1))
                continue
            if not isinstance(res, dict):
                raise _Unfetched(f"unexpected result {type(res).__name__}")
            return res
        raise _Unfetched(f"{type(err).__name__}: {err}")

    def _error_text(self, fut: Future) -> str:
        try:
            return _killed_text(fut.exception(timeout=FETCH_TIMEOUT_S))
        except Exception as e:  # the task erred and its exception could not be fetched either
            return f"the task erred on the cluster ({type(e).__name__} fetching its error)"

    @staticmethod
    def _cancel_reason(fut: Future) -> str:
        try:
            fut.result(timeout=5)
        except CancelledError as e:
            return str(getattr(e, "reason", "") or "cancelled")
        except Exception as e:  # not a cancellation after all
            return f"{type(e).__name__}: {e}"
        return ""

    def _lost_text(self, why: str) -> str:
        self._lost = True
        return f"the Dask scheduler {self.address} went away ({why}); the sweep stopped"

    def _note_worker(self, row: dict[str, Any]) -> None:
        """Count the row's worker as in use; say once per worker when it runs multi-threaded BLAS."""
        worker, blas = str(row.get("_worker", "?")), row.pop("_blas", "1")
        self._recent.append((time.monotonic(), worker))
        if blas != "1" and worker not in self._warned and (os.cpu_count() or 1) > 1:
            self._warned.add(worker)
            print(f"note: worker {worker} runs with multi-threaded BLAS: start workers with OPENBLAS_NUM_THREADS=1 "
                  "(one BLAS thread per worker is faster for sweep points)", file=sys.stderr)

