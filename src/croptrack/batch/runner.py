"""The Dask side: a client on an in-process LocalCluster sized to the machine, or on a running
cluster (`--scheduler tcp://HOST:PORT`), and a progress bar over finished futures."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from tqdm.auto import tqdm

from croptrack.errors import ConfigError

if TYPE_CHECKING:  # distributed is imported when a batch starts, not with the CLI
    from distributed import Client, Future


@contextmanager
def dask_client(
    scheduler: str | None = None,
    *,
    workers: int | None = None,
    threads_per_worker: int = 1,
    processes: bool = True,
    resources: dict[str, float] | None = None,
) -> Iterator[Client]:
    """A Client on `scheduler`, else on a LocalCluster of `workers` (default: one per core).

    Tracking is Python-bound, so the local cluster defaults to one single-threaded worker
    process per core. `resources` are the local workers' (e.g. {"GPU": 1}) for tasks that
    ask for them. Worker processes bind 127.0.0.1 only; the cluster is closed on exit.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None or resources:
            raise ConfigError("--workers and worker resources are for the local cluster only")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
        with client:
            yield client
        return
    from dask.system import CPU_COUNT

    with (
        LocalCluster(
            n_workers=workers or max(1, CPU_COUNT // threads_per_worker),
            threads_per_worker=threads_per_worker,
            processes=processes,
            host="127.0.0.1" if processes else None,  # threads talk in-process, no sockets
            dashboard_address="127.0.0.1:8787",
            resources=resources,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def dashboard(client: Client) -> str | None:
    """The dashboard's address, when the scheduler serves one.

    An in-process cluster's dashboard listens on 127.0.0.1, whatever host name Dask guesses.
    """
    port = client.scheduler_info().get("services", {}).get("dashboard")
    if port is None:
        return None
    if client.scheduler.address.startswith("inproc://"):
        return f"http://127.0.0.1:{port}/status"
    return client.dashboard_link


def completed(futures: Iterable[Future], *, total: int, desc: str, progress: bool) -> Iterator:
    """Futures as they finish (failed ones too), with a progress bar over them."""
    from distributed import as_completed

    futures = list(futures)
    with tqdm(total=total, desc=desc, unit=desc.rstrip("s") or "task", disable=not progress) as bar:
        for fut in as_completed(futures) if futures else ():
            yield fut
            bar.update()


def parse_resources(text: str | None) -> dict[str, float] | None:
    """ "GPU=1,MEM=2" -> {"GPU": 1.0, "MEM": 2.0} (Dask's worker-resource syntax)."""
    if not text:
        return None
    out: dict[str, float] = {}
    for part in text.split(","):
        key, sep, value = part.strip().partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise ConfigError(f"resources {text!r}: expected NAME=AMOUNT[,NAME=AMOUNT...]")
    return out
