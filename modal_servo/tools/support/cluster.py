"""
Sweeps on a Dask distributed cluster: `modal-servo sweep --cluster ADDRESS`.

`ADDRESS` is a running scheduler (`tcp://host:8786`: `dask scheduler` on one machine, `dask worker
tcp://host:8786 --nthreads 1` on each machine that has this package installed) or `local`, a
cluster of this machine's cores started for the sweep. Each cell is one task; the results are
the local pool's (a cell's run depends only on its draw). A cell whose task raised, or whose
worker died, is retried once and then recorded as an error; it never ends the sweep.
"""

from __future__ import annotations

RETRIES = 1  # a cell's task is tried again once, then its error is recorded


def connect(address: str, workers: int):
    """Return a dask Client for `address` ('local': a LocalCluster of `workers` processes)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - distributed is in requirements.txt
        raise RuntimeError("--cluster needs Dask distributed: pip install distributed") from exc
    if address == "local":
        import dask

        # a task whose worker died is tried once more, as one that raised (RETRIES)
        dask.config.set({"distributed.scheduler.allowed-failures": RETRIES})
        # one thread per worker: a cell is numpy-heavy, and BLAS threads would only contend
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40,
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
        return Client(cluster)
    return Client(address, timeout=30)


def cluster_map(function, jobs: list, address: str, workers: int = 2, progress=None,
                describe=None) -> list:
    """
    Run function(job) for every job on the cluster at `address`; return the results in any order.

    progress(fraction, result) follows each result; a job that fails twice (its exception, or a
    worker lost under it) gives describe(job, error text) in its place.
    """
    from distributed import as_completed

    client = connect(address, workers)
    try:
        futures = client.map(function, jobs, retries=RETRIES, pure=False)
        job_of = {f.key: job for f, job in zip(futures, jobs)}
        results = []
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - one lost cell must not end the sweep
                result = describe(job_of[future.key], f"{type(exc).__name__}: {exc}")
            results.append(result)
            if progress:
                progress(len(results) / len(jobs), result)
        return results
    finally:
        cluster = client.cluster  # None on a scheduler of its own: that one stays up
        client.close()
        if cluster is not None:
            cluster.close()
