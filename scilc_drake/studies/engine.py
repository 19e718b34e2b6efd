"""The one engine every parallel job runs on: ``dask.distributed``.

``scilc sweep``, ``scilc reproduce``, ``scilc robustness`` and the example
scripts hand their independent runs to :func:`run_parallel`, which runs them
on an embedded ``LocalCluster`` (processes with one thread each: pydrake holds
the GIL) or on an existing cluster (``scheduler="tls://HOST:PORT"`` or
``tcp://``: the processes ``dask scheduler`` and ``dask worker`` a user
started, on this machine or others, each with scilc-drake installed), and
yields each result as it finishes.

Security: whoever can talk to a Dask scheduler runs code as its workers. The
local cluster therefore listens on 127.0.0.1 only, serves no dashboard, and
speaks TLS with credentials made for it alone (``Security.temporary()``, in
memory): a client without them cannot connect, another local user included.
A ``tls://`` scheduler is reached with the certificates of
:func:`scheduler_security` (or Dask's own configuration,
``DASK_DISTRIBUTED__COMM__TLS__CA_FILE`` and ``..._CLIENT__CERT|KEY``); a
``tcp://`` scheduler authenticates nobody, which is its owner's choice.

No Drake here; the workers import what the task needs.
"""

from __future__ import annotations

import asyncio
import logging
import os
import ssl
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import describe_path

CONNECT_TIMEOUT_S = 5.0
WORKERS_WAIT_S = 30.0  # for a --scheduler's first worker
WORKERS_PER_CORE = 4  # --workers above this many per core is refused
# the protocols a --scheduler may use (ucx needs ucx-py and a UCX network;
# inproc is this process only)
SCHEDULER_PROTOCOLS = ("tcp", "tls", "ws", "wss")
ENCRYPTED_PROTOCOLS = ("tls", "wss")
# While the local cluster runs, a stranger's bytes on one of its ports (a
# failed TLS handshake, garbage: they go no further than the handshake) are not
# the run's errors: Dask's comm layer (handshakes, dropped connections) shows
# only CRITICAL records and tornado's connection warnings only errors. Real
# errors still show: the scheduler's and the core's loggers and
# tornado.application (an unhandled error in a callback) are left as they are.
QUIET_LOGGERS = {"distributed.comm": logging.CRITICAL, "tornado.general": logging.ERROR}
# the local cluster's HTTP servers (scheduler's and workers') serve nothing:
# no dashboard, no task or worker pages for another local user to read
HTTP_ROUTES = {
    "distributed.scheduler.http.routes": [],
    "distributed.worker.http.routes": [],
}
# A quiet worker: the local cluster's workers run one cell at a time, and
# pydrake's AdvanceTo releases the GIL, so every callback of the worker's event
# loop (the statistical profiler every 10 ms, the admin tick every 20 ms, the
# system monitor every 0.5 s and its GIL contention probe every 1 ms) takes
# the GIL from the cell. Together they cost the cells ~5-15 % (each alone
# less); this set measured 1.00-1.04 against a clean process (cells timed
# with and without it; benchmarks/sweep_benchmark.py --overhead measures it).
# The Nanny hands this configuration to the worker processes it starts; a
# --scheduler's own workers keep theirs (start them with these settings in
# DASK_DISTRIBUTED__... variables or a dask config file).
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "10s",
    "distributed.admin.system-monitor.gil.enabled": False,
}


class EngineError(InputError):
    """The engine cannot start or reach its cluster (one line, for the user)."""


def default_workers() -> int:
    """One worker per core (at least one)."""
    return max(1, os.cpu_count() or 1)


def max_workers() -> int:
    """The most local worker processes: WORKERS_PER_CORE per core."""
    return WORKERS_PER_CORE * default_workers()


def check_workers(count: int) -> int:
    """``count`` local workers if the machine can hold them; EngineError if not."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise EngineError(f"--workers must be an integer >= 1, got {count!r}")
    if count > max_workers():
        raise EngineError(
            f"--workers {count}: at most {max_workers()} on this machine "
            f"({WORKERS_PER_CORE} per core, {default_workers()} cores)"
        )
    return count


def scheduler_security(ca_file=None, cert_file=None, key_file=None) -> object | None:
    """The ``distributed.security.Security`` that reaches a ``tls://`` scheduler:
    the CA that signed the scheduler's certificate, this client's certificate
    and its key (``key_file`` None: the key is in ``cert_file``); encryption
    required. None when no file is given (Dask's configuration then applies).

    Raises:
        EngineError: a file is missing, unreadable or not a certificate/key.
    """
    from distributed.security import Security

    given = {"CA": ca_file, "certificate": cert_file, "key": key_file}
    if all(path is None for path in given.values()):
        return None
    if ca_file is None or cert_file is None:
        raise EngineError(
            "a TLS scheduler needs its CA file and this client's certificate "
            "(and key, unless it is in the certificate file)"
        )
    for what, path in given.items():
        if path is not None and not os.path.isfile(path):
            kind = describe_path(path)
            raise EngineError(
                f"the scheduler's {what} file {path} "
                + (f"is {kind}, not a file" if kind else "does not exist")
            )
    security = Security(
        tls_ca_file=str(ca_file),
        tls_client_cert=str(cert_file),
        tls_client_key=None if key_file is None else str(key_file),
        require_encryption=True,
    )
    try:
        security.get_connection_args("client")  # loads and checks the files
    except (OSError, ssl.SSLError, ValueError) as error:
        raise EngineError(
            f"cannot use the scheduler's certificates: {_one_line(error)}"
        ) from None
    return security


def _one_line(error: BaseException, limit: int = 160) -> str:
    return " ".join(str(error).split())[:limit] or type(error).__name__


def scheduler_address(scheduler: str, security=None) -> tuple[str, object]:
    """(the full address, the Security to reach it with); EngineError for a
    protocol scilc cannot use or a TLS scheduler without credentials."""
    from distributed.security import Security

    address = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    protocol = address.split("://", 1)[0].lower()
    if protocol not in SCHEDULER_PROTOCOLS:
        raise EngineError(
            f"--scheduler {address}: protocol {protocol}:// is not supported "
            f"(use {' or '.join(p + '://' for p in SCHEDULER_PROTOCOLS[:2])})"
        )
    security = security if security is not None else Security()  # Dask's config
    if protocol in ENCRYPTED_PROTOCOLS and not (
        security.tls_ca_file and security.tls_client_cert
    ):
        raise EngineError(
            f"--scheduler {address}: a {protocol}:// scheduler needs certificates "
            "(the CA file and this client's certificate and key, or Dask's "
            "DASK_DISTRIBUTED__COMM__TLS__CA_FILE, ..._CLIENT__CERT, ..._CLIENT__KEY)"
        )
    return address, security


async def _handshake(address: str, security, timeout_s: float) -> None:
    from distributed.comm import connect

    comm = await asyncio.wait_for(
        connect(address, timeout=timeout_s, **security.get_connection_args("client")),
        timeout_s,
    )
    await comm.close()


def probe_scheduler(address: str, security, timeout_s: float = CONNECT_TIMEOUT_S):
    """Connect and shake hands with ``address`` within ``timeout_s`` (Dask's
    Client waits for a handshake forever: a port that answers something else,
    a web server say, would hang it). EngineError if that fails."""
    from concurrent.futures import ThreadPoolExecutor

    # a thread of its own: the caller may be inside an event loop already
    with ThreadPoolExecutor(1) as pool:
        done = pool.submit(asyncio.run, _handshake(address, security, timeout_s))
    try:
        done.result()
    except (OSError, TimeoutError, ValueError) as error:
        detail = _one_line(error) if str(error) else "no Dask handshake"
        raise EngineError(
            f"cannot reach the Dask scheduler at {address} within "
            f"{timeout_s:g} s ({detail})"
        ) from None
    except Exception as error:  # noqa: BLE001 - a peer that is no scheduler
        raise EngineError(
            f"{address} is not a Dask scheduler ({type(error).__name__}: "
            f"{_one_line(error)})"
        ) from None


@contextmanager
def quiet_comm_logs():
    """While the local cluster runs: QUIET_LOGGERS at their levels; restored
    after."""
    loggers = {logging.getLogger(name): level for name, level in QUIET_LOGGERS.items()}
    before = {logger: logger.level for logger in loggers}
    for logger, level in loggers.items():
        logger.setLevel(level)
    try:
        yield
    finally:
        for logger, level in before.items():
            logger.setLevel(level)


@contextmanager
def dask_client(
    workers: int | None = None, scheduler: str | None = None, security=None
):
    """A ``dask.distributed.Client``: of a new LocalCluster of ``workers``
    processes (one thread each; on 127.0.0.1, TLS with temporary credentials,
    no dashboard), or of the cluster at ``scheduler`` (reached with
    ``security``, see :func:`scheduler_security`, else Dask's configuration).

    Raises:
        EngineError: the scheduler is unreachable within CONNECT_TIMEOUT_S, its
            protocol is unsupported or it needs certificates not given, the
            worker count is out of bounds, or the local cluster does not start.
    """
    import dask
    from distributed import Client, LocalCluster
    from distributed.security import Security

    if scheduler is not None and workers is not None:
        raise EngineError("give --workers or --scheduler, not both")
    if scheduler is not None:
        address, security = scheduler_address(scheduler, security)
        probe_scheduler(address, security)
        try:
            client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", security=security)
        except (OSError, TimeoutError, ValueError) as error:
            raise EngineError(
                f"cannot reach the Dask scheduler at {address} within "
                f"{CONNECT_TIMEOUT_S:g} s ({_one_line(error)})"
            ) from None
        try:
            try:
                client.wait_for_workers(1, timeout=WORKERS_WAIT_S)
            except TimeoutError:
                raise EngineError(
                    f"the Dask scheduler at {address} has no workers (none joined "
                    f"within {WORKERS_WAIT_S:g} s; start 'dask worker {address}')"
                ) from None
            yield client
        finally:
            client.close()
        return
    count = check_workers(default_workers() if workers is None else workers)
    with quiet_comm_logs(), dask.config.set({**HTTP_ROUTES, **QUIET_WORKERS}):
        try:
            security = Security.temporary()
        except ImportError as error:
            raise EngineError(f"cannot secure the local cluster: {error}") from None
        try:
            cluster = LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                protocol="tls://",
                security=security,
                silence_logs=logging.ERROR,
                # no dashboard; the HTTP server Dask starts anyway is on
                # 127.0.0.1, a free port, with no routes (HTTP_ROUTES)
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            )
        except Exception as error:  # noqa: BLE001 - reported as one line
            raise EngineError(
                f"cannot start a local Dask cluster: {_one_line(error)}"
            ) from None
        try:
            client = Client(cluster, security=security)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def run_parallel(
    function: Callable,
    items: Iterable,
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
) -> Iterator[tuple[object, object]]:
    """(item, function(item)) for every item, in the order they finish.

    On ``client`` (a dask Client) when given, else on :func:`dask_client`'s.
    A task's exception is raised here (a task that must not stop the others
    catches its own). Interrupting the loop (Ctrl-C, a break) cancels what
    has not finished.
    """
    items = list(items)
    if not items:
        return
    if client is not None:
        yield from _run_on(client, function, items)
        return
    with dask_client(workers, scheduler) as own:
        yield from _run_on(own, function, items)


def _run_on(client, function, items):
    from distributed import as_completed

    futures = client.map(function, items, pure=False)
    index = {future.key: k for k, future in enumerate(futures)}
    try:
        for future in as_completed(futures):
            yield items[index[future.key]], future.result()
            future.release()
    finally:
        pending = [future for future in futures if not future.done()]
        if pending:
            client.cancel(pending)
