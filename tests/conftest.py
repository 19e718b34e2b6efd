"""Fixtures several test modules use, and the suite's grouping for pytest-xdist.

Plain functions the tests call live in ``tests/helpers.py``.
"""

import json
import subprocess
import sys
import time

import pytest

from tests.helpers import THREE_LINK_URDF, tls_files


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
