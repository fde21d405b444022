"""The cluster engine of ``intraoral batch``: rows as tasks on a Dask distributed cluster.

Why Dask distributed (and not Ray): it is pure Python (a few MB of wheels, the optional extra
``pip install 'intraoral[cluster]'``), its scheduler and workers are plain processes started with
``dask scheduler`` / ``dask worker`` or in-process with ``LocalCluster`` in about a second, and a
row is an ordinary function call on picklable data. Ray brings a large native runtime (object
store, raylet, dashboard) whose start-up time and memory would dwarf a batch of short utterances on
small machines, and nothing in a row needs its actors or shared objects: each row is independent
and its inputs and outputs are a few hundred kilobytes.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import Callable, Iterator

from synth.errors import IntraoralError, MissingDependencyError

CONNECT_TIMEOUT_S = 20


def _distributed():
    try:
        import distributed
    except ImportError:
        raise MissingDependencyError("--engine dask needs Dask distributed: pip install 'intraoral[cluster]' "
                                     "(or pip install distributed)") from None
    return distributed


def dask_reports(jobs: list[dict], function: Callable[[dict], dict], *, workers: int,
                 address: str | None, worker_setup: Callable[[int], None] | None = None) -> Iterator[dict]:
    """``function(job)`` for every job on the Dask scheduler at ``address`` (``tcp://host:port``),
    or on a cluster of ``workers`` processes started here on 127.0.0.1 when ``address`` is None;
    yields the results as they finish. The workers must have intraoral installed. ``worker_setup(n)``
    runs first on each worker, ``n`` being the number of workers on its host."""
    distributed = _distributed()
    cluster = None
    try:
        if address is None:
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address=None,
                                               silence_logs=logging.ERROR)
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            close_cluster(cluster)
        raise IntraoralError(f"--address {address}: cannot reach the Dask scheduler ({exc})") from None
    try:
        hosts = Counter(info.get("host") for info in client.scheduler_info()["workers"].values())
        for host, count in hosts.items():
            on_host = [w for w, info in client.scheduler_info()["workers"].items() if info.get("host") == host]
            if worker_setup is not None:
                client.run(worker_setup, count, workers=on_host)
        futures = client.map(function, jobs, pure=False)
        for future in distributed.as_completed(futures):
            yield future.result()
    finally:
        client.close()
        if cluster is not None:
            close_cluster(cluster)


def close_cluster(cluster) -> None:
    """Close a cluster started here; a worker process slow to exit (a busy machine) is not an
    error of the batch: the nanny has already sent it the signal to stop."""
    import asyncio

    try:
        cluster.close(timeout=60)
    except (TimeoutError, asyncio.TimeoutError, asyncio.CancelledError):
        pass
