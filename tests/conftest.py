"""Fixtures several test modules use, and the suite's grouping for pytest-xdist.

Plain functions the tests call live in ``tests/helpers.py``.

``make test`` runs the suite on two workers (``-n 2 --dist loadgroup``). Every
test writes only below its own ``tmp_path`` (each worker has its own base
folder) and listens only on ports the system picks (``port=0``), so most run
side by side. The tests of a group in :data:`XDIST_GROUPS` run one after
another on one worker, because two of them at once would share something
that cannot be split, or would measure each other's load.

NumPy's BLAS runs one thread per process here (``make test`` sets it; this
file sets it too, for the processes tests start): with a thread per core in
each of two workers, a busy core makes OpenBLAS's threads spin against each
other, and the lifted analyses (SVDs and solves on 2,000 x 2,000 matrices)
took ~5x longer beside a second job (139 s against 25 s for the same two).
Dask's workers set the same by themselves.
"""

import json
import os
import subprocess
import sys
import time

import pytest

for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")

# NumPy reads the limits when it is first imported (here, through the helpers)
from tests.helpers import THREE_LINK_URDF, tls_files  # noqa: E402


@pytest.fixture
def tls_scheduler(tmp_path):
    """A `dask scheduler` with TLS on 127.0.0.1 (a free port) and no worker:
    (its address, the CA, certificate and key files that reach it), its files
    in the test's ``tmp_path``; stopped after the test."""
    ca, cert, key = tls_files(tmp_path)
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
         "127.0.0.1", "--port", "0", "--no-dashboard", "--protocol", "tls",
         "--tls-ca-file", str(ca), "--tls-cert", str(cert), "--tls-key", str(key),
         "--scheduler-file", str(scheduler_file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60  # a hang guard only
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        yield address, ca, cert, key
    finally:
        scheduler.terminate()
        try:
            scheduler.wait(30)
        except subprocess.TimeoutExpired:
            scheduler.kill()
            scheduler.wait()


@pytest.fixture(scope="module")
def three_link(tmp_path_factory):
    """The three-link planar arm's URDF (helpers.THREE_LINK_URDF), as a file."""
    path = tmp_path_factory.mktemp("arm") / "three_link.urdf"
    path.write_text(THREE_LINK_URDF)
    return path


# test module -> (group, why its tests must not run side by side)
XDIST_GROUPS = {
    # headless Chromium (two renderer processes, software GL) and Meshcat
    # servers: two browsers at once starve each other's page loads, and a
    # screenshot taken after a fixed wait then catches a half-drawn scene
    "test_meshcat.py": "browser",
    # robot-sim and hardware in real time (1 kHz status over LCM, a watchdog
    # on the wall clock): one such pair at a time, beside the other worker's
    # tests (the two-process tests in a network namespace give the watchdog
    # 2 s, so a busy core pauses them without stopping a healthy run)
    "test_lcm_robot.py": "real_time",
    # one `scilc reproduce` (a module fixture, ~14 s) that every test reads:
    # split over two workers, each would run it
    "test_reproduce.py": "reproduce",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = XDIST_GROUPS.get(item.path.name)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
