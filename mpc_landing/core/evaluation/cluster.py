"""A batch on a Dask distributed cluster (the optional extra ``mpc_landing[cluster]``).

The cluster is the lab's own: ``dask scheduler`` and ``dask worker tcp://HOST:8786`` on any
machines with mpc_landing installed (the same version: the stamp records the client's), or
dask-jobqueue on SLURM/PBS writing a scheduler file. Every job is one task
(:func:`batch.run_job`, pure: the same job gives the same record on any worker);
results come back with ``distributed.as_completed`` and are written by the caller as they
arrive. A task that fails (its worker lost more often than the scheduler's
``allowed-failures``, or the mission raising) is reported missing with the reason, the
others carry on. Ctrl-C cancels what is still queued. ROS-free.
"""

from __future__ import annotations

from typing import Callable, Sequence


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ImportError("a Dask cluster needs the 'distributed' package: "
                          "pip install 'mpc_landing[cluster]'") from None
    return distributed


def connect(scheduler: str | None = None, scheduler_file: str | None = None, timeout_s: float = 30.0):
    """A ``distributed.Client`` on ``scheduler`` (``tcp://host:8786``) or the cluster that
    ``scheduler_file`` names; a clear error if neither answers within ``timeout_s``."""
    distributed = _import_distributed()
    try:
        if scheduler_file:
            return distributed.Client(scheduler_file=scheduler_file, timeout=timeout_s)
        return distributed.Client(scheduler, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        where = scheduler_file or scheduler
        raise ConnectionError(f"no Dask scheduler at {where}: {exc}") from None


def run_on_dask(jobs: Sequence, spec, finished: Callable[[dict], None], missing: dict,
                scheduler: str | None = None, scheduler_file: str | None = None,
                client=None) -> None:
    """Run every job on the cluster; ``finished(record)`` as each comes back, failures into
    ``missing`` {job index: reason}. ``client``: an open Client (kept open), else one is
    opened on ``scheduler`` / ``scheduler_file`` and closed at the end."""
    distributed = _import_distributed()
    from mpc_landing.core.evaluation.batch import run_job

    own = client is None
    if own:
        client = connect(scheduler, scheduler_file)
    futures = {}
    try:
        # One copy on one worker, under a key of its own; the others fetch it once. Not
        # broadcast=True: it hung this suite once (dask/distributed#4907, open: scatter
        # with broadcast hangs sporadically), and the active memory manager may drop the
        # replicas anyway.
        spec_f = client.scatter(spec, hash=False)
        for job in jobs:
            # A key per job (not a hash of the arguments): a resumed batch resubmits it.
            fut = client.submit(run_job, job, spec_f, key=f"mission-{job.index}-{job.cell}-"
                                f"{job.seed}-{id(futures)}", pure=False, retries=1)
            futures[fut] = job.index
        for fut in distributed.as_completed(list(futures)):
            try:
                finished(fut.result())
            except Exception as exc:                     # KilledWorker, CancelledError, ...
                missing[futures[fut]] = f"{type(exc).__name__}: {exc}"
    except BaseException:
        if futures:
            try:
                client.cancel(list(futures))
            except Exception:
                pass
        raise
    finally:
        if own:
            client.close()
