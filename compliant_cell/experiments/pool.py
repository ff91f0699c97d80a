"""Episodes on Dask distributed: the machinery of ``cell sweep`` and ``cell paper``.

An :class:`EpisodePool` submits :class:`Job` s to a Dask cluster: by default a ``LocalCluster``
started inside the command (``workers`` processes of one thread each, no dashboard), or the
running scheduler at ``scheduler`` (``tcp://host:8786``), whose workers may be on other
machines (``dask scheduler`` and ``dask worker`` with this package installed; see
docs/deploy.md). Each episode runs on the sweep path in its worker's process (the sim's and
both impedance controllers' cores in one thread, no bus: ``services.direct``): a lockstep
episode there equals, bit for bit, the same episode fused and over processes. Dask hands a job
whose worker died to another worker, so a lost worker loses no result; and each result depends
only on its job, so what a run returns does not depend on how many workers there are or which
ran what.

Why Dask rather than Ray (both on PyPI here): a 2-worker ``LocalCluster`` starts in under 2 s on
this 2-core machine and a trivial task costs about 1.6 ms, nothing beside episodes of seconds;
its workers are plain processes started with ``dask worker ADDRESS`` on any machine, with no
object store or head-node services to size on 2 cores.
"""

from __future__ import annotations

import logging
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from ..protocol.errors import UserError
from . import WORKER_TIMEOUT_S
from .episode import EpisodeRequest, EpisodeResult, run_direct

__all__ = ["Job", "EpisodePool", "run_job", "Progress", "WORKER_TIMEOUT_S"]

#: How long to try to reach a given scheduler (s): Dask retries until then.
CONNECT_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Job:
    """An episode to run, and whether to return its ground truth over time (depth,
    misalignment, contact force) too."""

    request: EpisodeRequest
    trajectory: bool = False


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return "local"


def run_job(job: Job) -> tuple[EpisodeResult, str]:
    """Run ``job`` on the sweep path (``episode.run_direct``: the sim's and both controllers'
    cores, no bus); return its result and the worker's name (this runs in a Dask worker)."""
    worker = _worker_name()
    truth: list | None = [] if job.trajectory else None
    result = run_direct(job.request, truth)
    if truth is not None:  # every 10 ticks: t (s), depth (mm), misalignment (deg), N
        result = result.model_copy(update={"trajectory": [
            [m.stamp_ns / 1e9, m.depth * 1e3, m.misalignment_deg, m.contact_force]
            for m in truth]})
    return result, worker


class Progress:
    """A progress bar of episodes (count, rate, ETA) on a terminal; plain lines otherwise (one
    per episode, with the same figures). ``total`` may grow as a sweep adds angles.

    The ETA counts the work still to come: by default the episodes known and not finished
    (``total - n``); once the work gives an upper bound of what may still come
    (:meth:`bound_by`: a sweep's chains up to their last angle), that bound, and the ETA says
    it is one ("ETA <= ..."). ``clock``: seconds, monotonic (a fake one in tests)."""

    def __init__(self, label: str, total: int = 0, stream=None,
                 clock: Callable[[], float] = time.monotonic):
        self.label = label
        self.stream = stream or sys.stderr
        self.total = total
        self.n = 0
        self.clock = clock
        self.t0 = clock()
        #: At most how many episodes are still to come (``None``: ``total - n``, exactly).
        self._at_most: Callable[[], int] | None = None
        self._bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit="episode", file=self.stream,
                             dynamic_ncols=True)

    def add(self, more: int) -> None:
        """``more`` episodes were added to the work."""
        self.total += more
        self._show_total()

    def bound_by(self, at_most: Callable[[], int]) -> None:
        """``at_most()`` is how many episodes at most are still to come, the running ones
        included (the work's own count, asked at every finished episode: a sweep's chains may
        stop before their last angle)."""
        self._at_most = at_most
        self._show_total()

    def left(self) -> int:
        """Episodes still to come: the bound if one is given, else those known."""
        return self.total - self.n if self._at_most is None else self._at_most()

    def eta(self) -> str:
        """The time the episodes still to come take at the rate so far (``-``: not known)."""
        elapsed = self.clock() - self.t0
        left = self.left()
        if not (self.n and elapsed > 0 and left > 0):
            return "-"
        bound = "<= " if self._at_most is not None else ""
        return f"{bound}{left * elapsed / self.n:.0f} s"

    def _show_total(self) -> None:
        if self._bar is not None:  # tqdm's own ETA then counts the bound too
            self._bar.total = self.n + self.left()
            self._bar.refresh()

    def done(self, what: str = "") -> None:
        """One episode finished (``what``: a short note on it)."""
        self.n += 1
        if self._bar is not None:
            self._show_total()
            self._bar.set_postfix_str(f"ETA {self.eta()}" + (f"; {what}" if what else ""),
                                      refresh=False)
            self._bar.update(1)
            return
        elapsed = self.clock() - self.t0
        rate = self.n / elapsed if elapsed > 0 else 0.0
        left = self.left()
        known = f"{self.n}/{self.n + left}" if self._at_most is None or not left else (
            f"{self.n}/at most {self.n + left}")
        print(f"{self.label} {known} episodes, {rate * 60:.1f}/min, ETA {self.eta()}"
              f"{'; ' + what if what else ''}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class EpisodePool:
    """A Dask client: of a local cluster of ``workers`` processes (default), or of the
    scheduler at ``scheduler``, which must have a worker within ``worker_timeout_s`` (the
    wait is announced on stderr: a scheduler without workers would otherwise look hung)."""

    def __init__(self, workers: int = 2, scheduler: str | None = None,
                 start_timeout_s: float = 120.0, worker_timeout_s: float = WORKER_TIMEOUT_S):
        from distributed import Client, LocalCluster

        # the scheduler's and workers' news (started, closing comms, ...) are not the user's
        for name in ("distributed", "distributed.scheduler", "distributed.nanny",
                     "distributed.core", "distributed.worker", "distributed.http.proxy"):
            logging.getLogger(name).setLevel(logging.WARNING)
        if scheduler is None and workers < 1:
            raise UserError(f"--workers must be >= 1 (or give --scheduler), got {workers}")
        self.cluster = None
        #: Every job run on this pool, its result and worker (:meth:`run`).
        self._finished: dict[Job, tuple[EpisodeResult, str]] = {}
        if scheduler is None:
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster, timeout=start_timeout_s)
        else:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as err:
                raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
            if not self.workers:
                print(f"[dask] no worker at the scheduler at {scheduler} yet: waiting "
                      f"{worker_timeout_s:g} s for one (--worker-timeout)", file=sys.stderr,
                      flush=True)
            try:
                self.client.wait_for_workers(1, timeout=worker_timeout_s)
            except TimeoutError:
                self.client.close()
                raise UserError(f"the Dask scheduler at {scheduler} has no workers after "
                                f"{worker_timeout_s:g} s (start some: dask worker "
                                f"{scheduler} --nthreads 1)") from None

    @classmethod
    def on(cls, client) -> EpisodePool:
        """A pool on a Dask ``client`` of one's own (of a cluster in this process, say): its
        workers run the episodes; closing the pool closes the client, not its cluster."""
        pool = cls.__new__(cls)
        pool.client, pool.cluster, pool._finished = client, None, {}
        return pool

    @property
    def workers(self) -> int:
        """How many workers the cluster has now."""
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def run(self, jobs: Iterable[Job],
            on_result: Callable[[Job, EpisodeResult, str], Iterable[Job]] | None = None,
            progress: Progress | None = None) -> list[tuple[Job, EpisodeResult]]:
        """Run ``jobs``; ``on_result(job, result, worker)`` may return further jobs to run.
        Returns every (job, result) in the order they finished. An episode that raises, or
        whose parameters changed under it (:class:`.episode.ParamsChanged`), stops the run with
        its error; one whose worker dies runs again on another. A job this pool has run before
        (an equal request: Table II's repetitions are the sweep's at that angle) is not run
        again: its result depends only on the job, and it comes back as it did then."""
        from distributed import as_completed

        pending = list(jobs)
        if progress is not None:
            progress.add(len(pending))
        futures = {}
        known: deque[tuple[Job, tuple[EpisodeResult, str]]] = deque()
        queue = as_completed([])

        def submit(job: Job) -> None:
            if job in self._finished:  # run before on this pool: its result again
                known.append((job, self._finished[job]))
                return
            fut = self.client.submit(run_job, job, pure=False)
            futures[fut.key] = job
            queue.add(fut)

        done: list[tuple[Job, EpisodeResult]] = []
        for j in pending:
            submit(j)
        while known or not queue.is_empty():
            if known:
                job, (result, worker) = known.popleft()
            else:
                fut = next(queue)
                job = futures.pop(fut.key)
                try:
                    result, worker = fut.result()
                except Exception as err:
                    raise RuntimeError(f"episode {job.request} failed: {type(err).__name__}: "
                                       f"{err}") from err
            done.append((job, result.counted()))  # a table's episode ran its own parameters
            self._finished[job] = (result, worker)
            more = list(on_result(job, result, worker)) if on_result is not None else []
            if progress is not None:
                progress.add(len(more))
                r = job.request
                friction = "" if r.scene.friction.enabled else ", no joint friction"
                progress.done(f"{r.config} {r.angle_deg:+g} deg seed {r.seed}{friction}: "
                              f"{result.outcome}")
            for j in more:
                submit(j)
        return done

    def map(self, fn: Callable, items: Iterable) -> Iterator[tuple[object, object]]:
        """Run ``fn(item)`` for every item on the cluster (``fn`` importable by the workers:
        a module-level function of this package); yield ``(item, result)`` as they finish.
        Work that is not an episode of a sweep (a demonstration learned from, for one) uses
        the same engine, and a lost worker loses nothing here either."""
        from distributed import as_completed

        items = list(items)
        futures = [self.client.submit(fn, item, pure=False) for item in items]
        which = {fut.key: item for fut, item in zip(futures, items, strict=True)}
        for fut in as_completed(futures):
            item = which.pop(fut.key)
            try:
                result = fut.result()
            except Exception as err:
                raise RuntimeError(f"{fn.__name__}({item!r}) failed: {type(err).__name__}: "
                                   f"{err}") from err
            yield item, result

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self) -> EpisodePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
