"""Installed the way users install: a built wheel, in a fresh venv, outside the checkout.

The wheel must carry everything the tool needs at run time (the bundled arm,
the shipped scenarios) and find it through the package. The fresh venv gets
the wheel alone (--no-deps); its dependencies come from this venv's
site-packages through a .pth line (a folder added that way is not a site
folder, so this venv's editable scilc_drake does not leak in).
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


# what a copy of the checkout to build from leaves out: this venv, the
# outputs of runs, builds and caches
NOT_COPIED = (".venv", ".git", "results", "build", "mutants", "_build", "*.egg-info",
              "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis")  # fmt: skip


def test_the_wheel_runs_from_another_folder(tmp_path):
    # built from a copy: pip builds in the source folder (setuptools writes
    # build/ and scilc_drake.egg-info/ there), which other tests read while
    # this one runs beside them
    source = tmp_path / "source"
    shutil.copytree(
        REPO, source, symlinks=True, ignore=shutil.ignore_patterns(*NOT_COPIED)
    )
    dist = tmp_path / "dist"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(source),
            "--no-deps",
            "-q",
            "-w",
            dist,
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("scilc_drake-*.whl")
    with zipfile.ZipFile(wheel) as archive:  # typed: its annotations are read
        assert "scilc_drake/py.typed" in archive.namelist()
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    site = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    environment = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": ""}

    def scilc(*args):
        result = subprocess.run(
            [venv / "bin" / "scilc", *map(str, args)],
            cwd=elsewhere,
            capture_output=True,
            text=True,
            env=environment,
        )
        assert result.returncode == 0, result.stderr
        return result.stdout

    where = subprocess.run(
        [python, "-c", "import scilc_drake; print(scilc_drake.__file__)"],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert where.startswith(str(venv)), where  # the installed copy, not the checkout
    shown = scilc("show-scenario", "sim2")
    assert "\nrobot:\n" in shown and "\n  model: " in shown  # the arm's model file
    assert "panda_joint7" in scilc(
        "show-scenario", "sim2", "--scenario", "panda_circle"
    )
    # reproduce runs both simulations (each a process start less than
    # running sim1 and sim2 on their own as well)
    scilc("reproduce", "--sim1-iterations", "1", "--sim2-iterations", "1", "--out", "r",
          "--quiet")  # fmt: skip
    summary = json.loads(
        (
            elsewhere / "r" / "sim2_impedance-inverse_stretch" / "summary.json"
        ).read_text()
    )
    assert summary["iterations"][0]["max_force"] > 0
    assert (elsewhere / "r" / "sim1_stretch_speed" / "summary.json").is_file()
    assert (elsewhere / "r" / "report.md").is_file()
