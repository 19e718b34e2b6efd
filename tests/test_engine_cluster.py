"""The Dask engine (studies.engine): the local cluster admits only its own
client, schedulers it cannot use are one line, TLS certificates from the
command line and the Dask configuration, the worker count, and run_parallel
cancelling pending tasks when one fails, its loop is left or Ctrl-C comes.
"""

import functools
import http.server
import operator
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from scilc_drake.studies import engine
from tests.helpers import (
    ONE_CELL,
    SCILC,
    expect_bad_input,
    one_line_exit_2,
    run_cli,
    spec_file,
    tls_files,
)

# ---- the engine: what has not finished is cancelled ----------------------------------
# Every task but the first waits at a gate (a file) the test opens once the
# loop is over; a task left pending then must never run. One may already be
# running at the gate (a worker cannot stop it): it alone passes.
GATED = 6


def _gated_task(item: str, folder: str) -> str:
    """Runs on a Dask worker: 'fail' raises, 'first' returns at once, any
    other item waits for the gate, then leaves a file named after it."""
    if item == "fail":
        raise ValueError("this cell is broken")
    if item != "first":
        deadline = time.monotonic() + 60
        while not Path(folder, "gate").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        Path(folder, f"ran_{item}").touch()
    return item


@pytest.fixture(scope="module")
def dask_client():
    from scilc_drake.studies.engine import dask_client as make

    # a cluster that outlives the loop, as a --scheduler's does; two workers,
    # so "first" runs even if the scheduler hands a gated item out before it
    # (with one, a gated item could hold the only thread until its deadline)
    with make(workers=2) as client:
        yield client


def gated(first: str, folder: Path) -> tuple:
    """(the task, its items: ``first`` then GATED gated ones)."""
    task = functools.partial(_gated_task, folder=str(folder))
    return task, [first, *(f"item{k}" for k in range(GATED))]


def ran_past_the_gate(folder: Path) -> list[str]:
    """The gated items that ran once the gate opened (cancelled ones do not)."""
    time.sleep(0.5)  # the cancellation reaches the worker
    (folder / "gate").touch()
    time.sleep(1.5)  # time for every gated task to run, had it not been cancelled
    return sorted(p.name for p in folder.glob("ran_*"))


def test_a_failed_task_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling pending futures when a task fails."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("fail", tmp_path)
    with pytest.raises(ValueError, match="this cell is broken"):
        for _ in run_parallel(task, items, client=dask_client):
            pass
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_a_loop_left_early_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling when its loop is left (a break)."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("first", tmp_path)
    results = run_parallel(task, items, client=dask_client)
    assert next(results) == ("first", "first")
    results.close()  # what a break does to the loop's generator
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_an_interrupt_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling on Ctrl-C (SIGINT while it waits)."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("first", tmp_path)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        with pytest.raises(KeyboardInterrupt):
            for item, _ in run_parallel(task, items, client=dask_client):
                assert item == "first"
                timer.start()  # Ctrl-C while it waits for the gated ones
    finally:
        timer.cancel()
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_sweep_passes_the_scheduler_certificates_from_the_command_line(
    tmp_path, capsys, monkeypatch, tls_scheduler
):
    """Against a TLS `dask scheduler` with no worker: without the files the
    sweep is refused for want of certificates, with them it gets as far as
    finding no worker (so the command line handed them to the engine)."""
    import scilc_drake.studies.engine as engine

    monkeypatch.setattr(engine, "WORKERS_WAIT_S", 1.0)
    spec = tmp_path / "spec.yaml"
    spec.write_text("simulation: sim1\nset: {iterations: 2}\naxes: {seed: [0, 1]}\n")
    out = tmp_path / "o"
    address, ca, cert, key = tls_scheduler
    expect_bad_input(
        ["sweep", spec, "--scheduler-ca", ca, "--out", out],
        capsys,
        "are for a --scheduler",
    )
    args = ["sweep", spec, "--scheduler", address, "--out", out, "--quiet"]
    expect_bad_input(args, capsys, "needs certificates")
    certificates = ["--scheduler-ca", ca, "--scheduler-cert", cert]
    expect_bad_input(
        [*args, *certificates, "--scheduler-key", key], capsys, "has no workers"
    )
    assert not out.exists()  # nothing left behind


def host_port(address: str) -> tuple[str, int]:
    host, port = address.split("://", 1)[1].rsplit(":", 1)
    return host, int(port)


# ---- the local cluster admits only its own client --------------------------
STRANGER = """
import sys
from distributed import Client
from distributed.security import Security
address, how = sys.argv[1:]
if how == "tcp":
    address = address.replace("tls://", "tcp://")
security = Security.temporary() if how == "own-certificate" else None
try:
    Client(address, timeout="3s", security=security).close()
except (OSError, TypeError, TimeoutError):
    sys.exit(3)
"""


def test_the_local_cluster_admits_only_its_own_client():
    def connects(address: str, how: str) -> bool:
        # another process, as another user would be (and a failed Client
        # collected inside a new one's start deadlocks distributed in-process)
        result = subprocess.run(
            [sys.executable, "-c", STRANGER, address, how],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode in (0, 3), result.stderr[-2000:]
        return result.returncode == 0

    # what is seen inside the cluster's block is asserted after it (a failed
    # assertion inside would be reported while the cluster is still up)
    with engine.dask_client(1) as client:
        address = client.scheduler.address
        workers = list(client.scheduler_info()["workers"])
        # a client without the credentials: no TLS, plain tcp, or a
        # certificate of its own (another user's Security.temporary())
        strangers = [
            connects(address, how) for how in ("plain", "tcp", "own-certificate")
        ]
        answer = client.submit(operator.mul, 6, 7).result()
        # no dashboard: Dask's HTTP server is on 127.0.0.1 and serves nothing
        http_address = client.cluster.scheduler.http_server.address
        port = client.cluster.scheduler.http_server.port
        codes = []
        for page in ("/status", "/info/main/workers.html", "/json/counts.json"):
            try:
                codes.append(
                    urllib.request.urlopen(
                        f"http://127.0.0.1:{port}{page}", timeout=5
                    ).status
                )
            except urllib.error.HTTPError as error:
                codes.append(error.code)
    assert address.startswith("tls://127.0.0.1:")
    assert len(workers) == 1 and workers[0].startswith("tls://127.0.0.1:")
    assert strangers == [False, False, False]
    assert answer == 42
    assert http_address == "127.0.0.1"
    assert codes == [404, 404, 404]


def test_strangers_bytes_on_the_cluster_ports_print_nothing(capfd):
    with engine.dask_client(1) as client:
        addresses = [client.scheduler.address, *client.scheduler_info()["workers"]]
        for address in addresses:
            for payload in (
                b"GET / HTTP/1.0\r\n\r\n",
                b"\xff" * 64,  # a frame length of 2**64-1 to the old tcp comm
                bytes(range(256)),
            ):
                with socket.create_connection(host_port(address), timeout=5) as raw:
                    raw.sendall(payload)
                    time.sleep(0.2)
        time.sleep(0.5)
        assert client.submit(operator.add, 1, 2).result() == 3
    err = capfd.readouterr().err
    assert "Traceback" not in err and "ERROR" not in err, err


# ---- --scheduler -------------------------------------------------------------
@pytest.mark.parametrize(
    "address, fragment",
    [
        ("ucx://127.0.0.1:8786", "protocol ucx:// is not supported"),
        ("inproc://127.0.0.1/1/1", "protocol inproc:// is not supported"),
        ("http://127.0.0.1:8786", "protocol http:// is not supported"),
        ("tls://127.0.0.1:8786", "a tls:// scheduler needs certificates"),
        ("wss://127.0.0.1:8786", "a wss:// scheduler needs certificates"),
    ],
)
def test_a_scheduler_scilc_cannot_use_is_one_line(tmp_path, capsys, address, fragment):
    out = tmp_path / "out"
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, ONE_CELL), "--out", out, "--scheduler", address],
        capsys,
    )
    one_line_exit_2(code, err, fragment)
    assert not out.exists()


def test_dask_configuration_gives_a_tls_scheduler_its_certificates(tmp_path):
    import dask

    ca, cert, key = tls_files(tmp_path)
    with dask.config.set(
        {
            "distributed.comm.tls.ca-file": str(ca),
            "distributed.comm.tls.client.cert": str(cert),
            "distributed.comm.tls.client.key": str(key),
        }
    ):
        address, security = engine.scheduler_address("tls://127.0.0.1:8786")
    assert address == "tls://127.0.0.1:8786"
    assert security.tls_ca_file == str(ca) and security.tls_client_key == str(key)


def test_scheduler_security_reads_the_certificates_or_says_why_not(tmp_path):
    ca, cert, key = tls_files(tmp_path)
    security = engine.scheduler_security(ca, cert, key)
    assert security.require_encryption is True
    assert (security.tls_ca_file, security.tls_client_cert) == (str(ca), str(cert))
    assert engine.scheduler_security() is None  # Dask's configuration applies
    (tmp_path / "bad.pem").write_text("not a certificate\n")
    for args, fragment in [
        ((ca, None, None), "needs its CA file and this client's certificate"),
        ((ca, tmp_path / "none.pem", key), "file " + str(tmp_path / "none.pem")),
        ((tmp_path / "bad.pem", cert, key), "cannot use the scheduler's certificates"),
    ]:
        with pytest.raises(engine.EngineError) as error:
            engine.scheduler_security(*args)
        assert fragment in str(error.value)


def test_a_tls_scheduler_is_reached_with_its_certificates_only(
    tmp_path, monkeypatch, tls_scheduler
):
    """The engine reaches a TLS scheduler with the files, and refuses it in
    one line without them; a scheduler no worker joins is refused in a
    bounded time, not waited on."""
    from distributed import Client

    monkeypatch.setattr(engine, "WORKERS_WAIT_S", 1.0)
    waits = []
    wait_for_workers = Client.wait_for_workers

    def bounded_wait(self, n_workers, timeout=None):
        waits.append(timeout)
        assert timeout is not None, "an unbounded wait for a worker"
        return wait_for_workers(self, n_workers, timeout=timeout)

    monkeypatch.setattr(Client, "wait_for_workers", bounded_wait)
    address, ca, cert, key = tls_scheduler
    with pytest.raises(engine.EngineError, match="needs certificates"):
        with engine.dask_client(scheduler=address):
            pass
    security = engine.scheduler_security(ca, cert, key)
    with pytest.raises(engine.EngineError) as error:  # connected: no worker
        with engine.dask_client(scheduler=address, security=security):
            pass
    assert str(error.value) == (
        f"the Dask scheduler at {address} has no workers (none joined within "
        f"1 s; start 'dask worker {address}')"
    )
    assert waits == [1.0]  # one wait, for WORKERS_WAIT_S


def test_a_web_server_as_scheduler_is_one_line_within_seconds(tmp_path):
    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):  # no access log in the test's output
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    out = tmp_path / "out"
    try:
        # Dask's Client alone waits for a handshake forever; the timeout here
        # is a hang guard: the bound is the handshake's, which the line names
        result = subprocess.run(
            [*SCILC, "sweep", str(spec_file(tmp_path, ONE_CELL)), "--out", str(out),
             "--scheduler", f"tcp://127.0.0.1:{server.server_address[1]}", "--quiet"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        server.shutdown()
        server.server_close()
    one_line_exit_2(result.returncode, result.stderr, "Dask scheduler")
    assert "within 5 s" in result.stderr or "not a Dask scheduler" in result.stderr
    assert not (out / ".lock").exists() and not (out / "sweep.json").exists()


# ---- workers, error classes ---------------------------------------------
def test_too_many_workers_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    count = engine.max_workers() + 1
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, ONE_CELL), "--out", out, "--workers", count],
        capsys,
    )
    one_line_exit_2(code, err, f"--workers {count}: at most {engine.max_workers()}")
    assert not out.exists()
    with pytest.raises(engine.EngineError, match="at most"):
        with engine.dask_client(1000 * engine.max_workers()):
            pass
    assert engine.check_workers(engine.max_workers()) == engine.max_workers()
