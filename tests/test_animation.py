"""``scilc plot DIR --animation FILE.gif``: a run converging, one frame per
iteration (scilc_drake.studies.animation.run_animation)."""

import numpy as np
import pytest
from PIL import Image

from scilc_drake.core.errors import InputError
from scilc_drake.studies import animation
from tests.helpers import expect_bad_input, run_cli


@pytest.fixture(scope="module")
def sim2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("animation") / "run"
    from scilc_drake.app.cli import main

    assert main(["sim2", "--iterations", "3", "--out", str(out), "--quiet"]) == 0
    return out


def frames_of(path):
    image = Image.open(path)
    frames, durations = [], []
    for index in range(image.n_frames):
        image.seek(index)
        frames.append(np.asarray(image.convert("RGB")))
        durations.append(image.info["duration"])
    return frames, durations


def test_one_frame_per_iteration_each_its_own_and_the_last_held(
    sim2_run, tmp_path, capsys
):
    target = tmp_path / "run.gif"
    assert run_cli(["plot", sim2_run, "--animation", target], capsys)[0] == 0
    frames, durations = frames_of(target)
    assert len(frames) == 3
    # iteration 1, 2 and 3 are three different pictures (a frame drawing the
    # same iteration again would repeat one)
    for a in range(3):
        for b in range(a + 1, 3):
            assert np.any(frames[a] != frames[b])
    assert durations[:2] == [250, 250] and durations[2] == 1000  # 4 per s, held
    # every 2nd iteration, the last always: iterations 1 and 3
    again = tmp_path / "every.gif"
    assert (
        run_cli(["plot", sim2_run, "--animation", again, "--every", "2"], capsys)[0]
        == 0
    )
    every_frames, _ = frames_of(again)
    assert len(every_frames) == 2
    assert np.array_equal(every_frames[0], frames[0])
    assert np.array_equal(every_frames[1], frames[2])


def test_bad_animation_requests_are_one_line(sim2_run, tmp_path, capsys):
    expect_bad_input(
        ["plot", sim2_run, "--animation", tmp_path / "a.png"], capsys, "needs a .gif"
    )
    expect_bad_input(
        [
            "plot",
            sim2_run,
            "--animation",
            tmp_path / "a.gif",
            "--out",
            tmp_path / "b.png",
        ],
        capsys,
        "not both",
    )
    expect_bad_input(
        ["plot", sim2_run, "--animation", tmp_path / "a.gif", "--every", "0"],
        capsys,
        "positive count",
    )
    existing = tmp_path / "there.gif"
    existing.write_bytes(b"mine")
    expect_bad_input(["plot", sim2_run, "--animation", existing], capsys, "--force")
    assert existing.read_bytes() == b"mine"  # nothing written over it


def test_the_frame_count_is_bounded_before_drawing(sim2_run, tmp_path, monkeypatch):
    monkeypatch.setattr(animation, "MAX_ANIMATION_FRAMES", 2)
    with pytest.raises(InputError, match="more than 2: give --every 2 "):
        animation.run_animation(sim2_run, tmp_path / "a.gif")
    assert not (tmp_path / "a.gif").exists()


def test_a_3d_path_is_drawn_in_its_own_plane_without_distortion():
    # a circle in a plane tilted 20 degrees, off the origin (as panda_circle's)
    angle = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    tilt = np.deg2rad(20)
    u = np.array([1.0, 0.0, 0.0])
    v = np.array([0.0, np.sin(tilt), np.cos(tilt)])
    circle = 0.15 * (np.outer(np.cos(angle), u) + np.outer(np.sin(angle), v))
    circle += [0.45, 0.1, 0.45]
    to_plane, _ = animation._plane_coordinates({"X_h_001": circle}, [1])
    drawn = to_plane(circle)
    assert drawn.shape == (50, 2)
    # an isometry of the plane: every distance as in 3-D, the radius 0.15
    distances_3d = np.linalg.norm(circle[:, None] - circle[None], axis=2)
    distances_2d = np.linalg.norm(drawn[:, None] - drawn[None], axis=2)
    np.testing.assert_allclose(distances_2d, distances_3d, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(drawn, axis=1), 0.15, rtol=1e-12)
    # a point off the plane is drawn at its foot in the plane
    off = circle[:1] + 0.3 * np.cross(u, v)
    np.testing.assert_allclose(to_plane(off), drawn[:1], atol=1e-12)
    # a planar task is drawn as it is
    flat, labels = animation._plane_coordinates({"X_h_001": circle[:, :2]}, [1])
    np.testing.assert_array_equal(flat(circle[:, :2]), circle[:, :2])
    assert labels == ("X (m)", "Y (m)")


def test_the_suggested_every_is_one_that_fits(monkeypatch):
    iterations = list(range(1, 401))
    monkeypatch.setattr(animation, "MAX_ANIMATION_FRAMES", 200)
    # every 2nd of 400 is 200 frames and the last (400) makes 201: 3 fits
    assert len(animation._every(iterations, 2)) == 201
    assert len(animation._every(iterations, 3)) == 134  # 1, 4, ..., 400
    assert animation._every([1, 2, 3], 2) == [1, 3]


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (lambda s, d: s.update(iterations=[1, 2]), "record 1 is not an iteration's"),
        (lambda s, d: s["iterations"][1].update(max_error=None), "record 2 needs"),
        (lambda s, d: s["iterations"][0].update(max_force=float("nan")), "finite"),
        (
            lambda s, d: [
                r.update(iteration=r["iteration"] + 100) for r in s["iterations"]
            ],
            "no iteration has both",
        ),
        (lambda s, d: d.__setitem__("X_002", d["X_002"] * np.nan), "X is not finite"),
        (lambda s, d: d.pop("X_r_003"), "X_r is missing"),
    ],
)
def test_a_damaged_run_is_one_line_not_a_traceback(
    sim2_run, tmp_path, capsys, damage, fragment
):
    import json
    import shutil

    run = tmp_path / "run"
    shutil.copytree(sim2_run, run)
    summary = json.loads((run / "summary.json").read_text())
    with np.load(run / "trajectories.npz") as loaded:
        arrays = {key: loaded[key] for key in loaded.files}
    damage(summary, arrays)
    (run / "summary.json").write_text(json.dumps(summary))
    np.savez(run / "trajectories.npz", **arrays)
    expect_bad_input(["plot", run, "--animation", tmp_path / "a.gif"], capsys, fragment)
    assert not (tmp_path / "a.gif").exists()


def test_records_that_are_not_records_are_one_line_for_plot_too(
    sim2_run, tmp_path, capsys
):
    import json
    import shutil

    run = tmp_path / "run"
    shutil.copytree(sim2_run, run)
    summary = json.loads((run / "summary.json").read_text())
    summary["iterations"][1] = {"iteration": "2"}
    (run / "summary.json").write_text(json.dumps(summary))
    expect_bad_input(
        ["plot", run, "--out", tmp_path / "a.png"], capsys, "record 2 is not"
    )
