"""The sweep and its Dask engine against hostile input.

The local cluster admits only its own client (TLS with temporary credentials,
127.0.0.1, no dashboard), strangers' bytes on its ports print nothing, a
``--scheduler`` is reached within seconds or refused in one line, ``--force``
removes only what a sweep wrote, a folder holds one study, cell files read
back are checked, and every size is bounded before anything is made.
"""

import http.server
import json
import math
import operator
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.studies import engine, sweep
from scilc_drake.studies.cells import cell_problem, run_cell, tasks_of
from scilc_drake.studies.folders import SweepFolder
from scilc_drake.studies.spec_fields import axis_form, normalize_value
from scilc_drake.studies.tables import table_rows
from tests.helpers import run_cli, spec_file, tls_files

SCILC = [sys.executable, "-m", "scilc_drake.app.cli"]
ONE_CELL = "simulation: sim1\nset: {iterations: 2}\naxes:\n  method: [stretch]\n"


def one_line_exit_2(code, err, fragment):
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert fragment in err, err


def host_port(address: str) -> tuple[str, int]:
    host, port = address.split("://", 1)[1].rsplit(":", 1)
    return host, int(port)


# ---- 1, 2: the local cluster admits only its own client --------------------------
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


# ---- 4, 5: --scheduler -------------------------------------------------------------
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


# ---- 11, 12: workers, error classes ---------------------------------------------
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


def test_sweep_and_engine_errors_are_input_errors():
    assert issubclass(sweep.SweepError, InputError)
    assert issubclass(engine.EngineError, InputError)


# ---- 6, 7: one study per folder; --force removes only a sweep's files -------------
def test_force_never_clears_a_folder_that_is_not_a_sweeps(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / ".ssh").mkdir(parents=True)
    (out / ".ssh" / "keep").write_text("key")
    (out / "notes.txt").write_text("notes")
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, ONE_CELL), "--out", out, "--force"], capsys
    )
    one_line_exit_2(code, err, "holds other files (.ssh, notes.txt) and no sweep.json")
    assert (out / ".ssh" / "keep").read_text() == "key"
    assert (out / "notes.txt").read_text() == "notes"
    assert sorted(p.name for p in out.iterdir() if p.name != ".lock") == [
        ".ssh",
        "notes.txt",
    ]


def test_one_study_per_folder_and_force_removes_only_the_sweeps_files(tmp_path, capsys):
    base = tmp_path / "base.yaml"
    base.write_text("iterations: 2\nilc: {method: stretch}\n")
    first = spec_file(
        tmp_path, "simulation: sim1\nscenario: base.yaml\naxes:\n  method: [stretch]\n"
    )
    key = sweep.load_spec(first).cell_key({"method": "stretch"})
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", first, "--out", out, "--workers", "1"], capsys)
    assert code == 0, err
    assert (out / "cells" / f"{key}.json").is_file()
    # an edited base scenario is another study: other cell keys, refused here
    base.write_text("iterations: 3\nilc: {method: stretch}\n")
    edited = sweep.load_spec(first)
    assert edited.cell_key({"method": "stretch"}) != key
    assert (
        edited.identity()["study"]
        != json.loads((out / "sweep.json").read_text())["study"]
    )
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    code, _, err = run_cli(["sweep", first, "--out", out], capsys)
    one_line_exit_2(code, err, "holds a sim1 sweep over method of another study")
    # so is another set with the same axis names
    other_set = spec_file(
        tmp_path, ONE_CELL.replace("iterations: 2", "iterations: 3"), "other.yaml"
    )
    code, _, err = run_cli(["sweep", other_set, "--out", out], capsys)
    one_line_exit_2(code, err, "of another study")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # --force replaces the sweep's own files and nothing else
    (out / "notes.txt").write_text("notes")
    (out / ".ssh").mkdir()
    (out / ".ssh" / "keep").write_text("key")
    (out / "cells" / "mine.txt").write_text("mine")
    code, _, err = run_cli(
        ["sweep", other_set, "--out", out, "--workers", "1", "--force"], capsys
    )
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "notes"
    assert (out / ".ssh" / "keep").read_text() == "key"
    assert (out / "cells" / "mine.txt").read_text() == "mine"
    assert not (out / "cells" / f"{key}.json").exists()
    new_key = sweep.load_spec(other_set).cell_key({"method": "stretch"})
    assert len(json.loads((out / "cells" / f"{new_key}.json").read_text())[
        "iterations"]) == 3  # fmt: skip
    assert "1 of 1 cells finished" in (out / "report.md").read_text()


def test_a_changed_axis_value_resumes_in_the_same_folder(tmp_path):
    """The identity leaves out the axis values: the same study with more (or
    other) values is the same folder; the cells are keyed by their values."""
    a = sweep.load_spec(spec_file(tmp_path, ONE_CELL))
    b = sweep.load_spec(
        spec_file(tmp_path, ONE_CELL.replace("[stretch]", "[stretch, zero-fill]"), "b")
    )
    assert a.identity() == b.identity()
    assert a.cell_key({"method": "stretch"}) == b.cell_key({"method": "stretch"})


# ---- 8: duplicate keys -------------------------------------------------------------
def test_a_duplicate_key_in_a_spec_is_refused(tmp_path, capsys):
    text = (
        "simulation: sim1\nset: {iterations: 2}\naxes:\n  method: [stretch]\n"
        "  method: [zero-fill]\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, text), "--out", out], capsys)
    one_line_exit_2(code, err, "duplicate key 'method' at line 5")
    assert not out.exists()


# ---- 9: cell files read back are checked ---------------------------------------
def read_back_cells(tmp_path, axes: str, cell_files):
    """A sim1 sweep folder over ``axes`` whose cells/ holds ``cell_files(tasks,
    good)`` ({key: file text}; good: a real finished cell of the first task),
    read back: (the spec, its tasks, the cells found good, the damaged ones)."""
    text = f"simulation: sim1\nset: {{iterations: 2}}\naxes:\n{axes}"
    spec = sweep.load_spec(spec_file(tmp_path, text))
    tasks = tasks_of(spec)
    good = run_cell(tasks[0])
    assert cell_problem(good, tasks[0]["key"], tasks[0]["values"], spec) is None
    out = tmp_path / "out"
    cells = out / "cells"
    cells.mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps(spec.identity()))
    for key, text in cell_files(tasks, good).items():
        (cells / f"{key}.json").write_text(text)
    folder = SweepFolder(out, spec)
    try:
        found, bad = folder.done()
    finally:
        folder.release()
    return spec, tasks, found, bad


def damaged(good: dict, task: dict, **changes) -> dict:
    """``good`` as ``task``'s cell, with ``changes`` (a None value: left out)."""
    result = {**good, "key": task["key"], "values": task["values"], **changes}
    return {k: v for k, v in result.items() if v is not None}


def test_damaged_cell_files_are_rerun_never_counted(tmp_path):
    def cell_files(tasks, good):
        record = good["iterations"][0]
        files = {
            tasks[0]["key"]: good,
            tasks[1]["key"]: damaged(good, tasks[1], iterations=[]),  # 'ok', none
            tasks[2]["key"]: {"key": tasks[2]["key"]},  # parses, lacks fields
            tasks[3]["key"]: damaged(
                good, tasks[3], iterations=[{**record, "max_error": math.nan}, record]
            ),
            tasks[4]["key"]: damaged(good, tasks[4], values=tasks[0]["values"]),
        }
        texts = {key: json.dumps(result) for key, result in files.items()}
        return {**texts, tasks[5]["key"]: "{not json"}

    axes = "  method: [stretch, zero-fill]\n  divergence_max_error: [100.0, 200.0, 300.0]\n"
    spec, tasks, found, bad = read_back_cells(tmp_path, axes, cell_files)
    assert list(found) == [tasks[0]["key"]]
    assert len(bad) == 5
    reasons = " ".join(bad)
    for reason in ("'ok' with 0 of 2 iterations", "no values", "max_error is not a "
                   "finite", "its values are not its key's"):  # fmt: skip
        assert reason in reasons, reasons
    iterations, runs = table_rows(spec, found)
    assert len(runs) == 1 and len(iterations) == 2


def test_a_tampered_cell_is_run_again(tmp_path, capsys):
    path = spec_file(tmp_path, ONE_CELL)
    spec = sweep.load_spec(path)
    (task,) = tasks_of(spec)
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps(spec.identity()))
    tampered = {"key": task["key"], "values": task["values"], "status": "ok",
                "message": "", "iterations": [], "wall_s": 0.0}  # fmt: skip
    (out / "cells" / f"{task['key']}.json").write_text(json.dumps(tampered))
    code, _, err = run_cli(["sweep", path, "--out", out, "--workers", "1"], capsys)
    assert code == 0, err
    assert "0 already done" in err and "1 to run" in err
    cell = json.loads((out / "cells" / f"{task['key']}.json").read_text())
    assert [r["iteration"] for r in cell["iterations"]] == [1, 2]


# ---- 10: sizes bounded before anything is made -----------------------------------
def test_too_many_cells_are_refused_before_any_is_made(tmp_path, capsys, monkeypatch):
    from scilc_drake.studies import loading

    made = []  # the axes whose values were made (a list of 10**12 for memory_m)
    axis_form = loading.axis_form

    def counted_only(name, given):
        count, make = axis_form(name, given)

        def making():
            made.append(name)
            raise AssertionError(f"axis {name}'s values were made")

        return count, making

    monkeypatch.setattr(loading, "axis_form", counted_only)
    text = (
        "simulation: sim1\naxes:\n  method: [stretch, zero-fill]\n"
        "  memory_m: {range: [1, 1000000000000]}\n"
    )
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, text), "--out", tmp_path / "out"], capsys
    )
    one_line_exit_2(
        code, err, "give 1,999,999,999,998 cells (method 2 x memory_m "
        "999,999,999,999); at most 100,000 in one sweep",
    )  # fmt: skip
    assert made == []  # counted, not made


@pytest.mark.parametrize(
    "arguments",
    [[0, 10], [3, 3], [5, 0], [0, 10, 3], [10, 0, -3], [0, 10, -1], [-7, 8, 4]],
)
def test_a_range_axis_is_counted_as_python_counts_it(arguments):
    count, make = axis_form("x", {"range": arguments})
    assert count == len(range(*arguments)) == len(make())


def test_integers_are_bounded_to_64_bits():
    assert normalize_value("memory_m", int, 2**63 - 1) == 2**63 - 1
    for value in (2**63, -(2**63) - 1, 10**30):
        with pytest.raises(sweep.SweepError, match="out of range"):
            normalize_value("memory_m", int, value)
    with pytest.raises(sweep.SweepError, match="out of range"):
        normalize_value("x", list[int], [1, 2**64])


def test_a_huge_spec_file_is_refused_before_it_is_read(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as stream:
        stream.truncate(5 * 10**6)  # sparse: no disk
    code, _, err = run_cli(["sweep", path, "--out", tmp_path / "out"], capsys)
    one_line_exit_2(code, err, "5,000,000 bytes; a sweep spec has at most")


def test_cell_files_damaged_in_subtler_ways_are_rerun(tmp_path):
    """A bool iteration number, a non-finite wall_s, a measure that is not a
    number, a JSON nested past the recursion limit."""

    def cell_files(tasks, good):
        first, second = good["iterations"]
        return {
            tasks[0]["key"]: json.dumps(good),
            tasks[1]["key"]: json.dumps(
                damaged(
                    good, tasks[1], iterations=[{**first, "iteration": True}, second]
                )
            ),
            tasks[2]["key"]: json.dumps(damaged(good, tasks[2], wall_s=math.nan)),
            tasks[3]["key"]: json.dumps(
                damaged(
                    good, tasks[3], iterations=[{**first, "phase_error_s": "x"}, second]
                )
            ),
            tasks[4]["key"]: "[" * 100_000 + "]" * 100_000,
        }

    axes = "  divergence_max_error: [100.0, 200.0, 300.0, 400.0, 500.0]\n"
    _, tasks, found, bad = read_back_cells(tmp_path, axes, cell_files)
    assert list(found) == [tasks[0]["key"]]
    assert len(bad) == 4, bad
