"""Atomic writes and the metrics every summary is built from."""

import json

import numpy as np
import pytest

from scilc_drake.core.results import (
    atomic_write,
    error_metrics,
    first_iteration_below,
    write_json,
)


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    write_json(path, {"iterations": [1, 2]})

    def broken(stream):
        stream.write(b'{"iterations": [1, 2, ')
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, broken)
    assert json.loads(path.read_text()) == {"iterations": [1, 2]}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_error_metrics_by_hand():
    metrics = error_metrics(np.array([3.0, -4.0, 0.0]))
    assert metrics["max_error"] == 4.0
    assert metrics["rms_error"] == pytest.approx(np.sqrt(25.0 / 3.0))
    # Vector errors use the Euclidean norm per sample: |(3, 4)| = 5.
    assert error_metrics(np.array([[3.0, 4.0], [0.0, 1.0]]))["max_error"] == 5.0


def test_first_iteration_below():
    assert first_iteration_below([2.0, 1.0, 0.1, 0.05], 0.05) == 3
    assert first_iteration_below([2.0, 1.0], 0.05) is None
