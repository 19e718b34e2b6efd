"""Meshcat: the recording opened in headless Chromium as a reader would, the live
drawing, and --meshcat-keep.

The only tests that open a Meshcat server: the suite runs with
DRAKE_ALLOW_NETWORK=package_map, which forbids Meshcat (Drake's Parser needs
'package_map' merely to be constructed; it downloads nothing for our URDF),
and these tests allow 'meshcat' for themselves. The screenshot tests need
Debian's chromium: `make test` and .ci/run install it when missing; CI sets
SCILC_REQUIRE_BROWSER=1 so a missing browser fails instead of skipping. The
other tests need no browser and always run.
"""

import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg

from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.sim2 import Sim2Settings, run_sim2
from scilc_drake.systems.visualization import (
    ACTUAL_COLOR,
    DESIRED_COLOR,
    LEGEND,
    ArmDrawing,
    record_run,
)

REPO = Path(__file__).resolve().parent.parent


def drawing_of(settings) -> ArmDrawing:
    """What a Simulation II scenario draws (as scilc sim2 passes it)."""
    return ArmDrawing(
        robot=settings.robot,
        task_space=settings.task_space,
        desired_path=settings.human.path,
        desired_period_s=settings.periods.desired_period_s,
        force_arrow_m_per_n=settings.visualization.force_arrow_m_per_n,
    )


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

if CHROMIUM is None and os.environ.get("SCILC_REQUIRE_BROWSER"):
    raise RuntimeError("SCILC_REQUIRE_BROWSER is set but chromium is not installed")
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed"
)


# A recording (Meshcat.StaticHtml) hands each command to the viewer from its
# own fetch() of a data: URL, and a glTF (the converted arm, the legend's
# textured labels) is drawn only once its parse has finished: the scene fills
# in over seconds, in no fixed order, later on a slower machine or browser.
# This script (run before the page's own) counts the commands the viewer
# handled and the objects it has put in the scene.
_COUNT_WHAT_IS_DRAWN = """
(() => {
  const drawn = {handled: 0, objects_sent: 0, objects_set: 0};
  window.__scilc_drawn = drawn;
  let instance;
  Object.defineProperty(window, "viewer", {
    configurable: true,
    get() { return instance; },
    set(viewer) {
      instance = viewer;
      const handle = viewer.handle_command.bind(viewer);
      viewer.handle_command = (command) => {
        drawn.handled += 1;
        if (command.type === "set_object") drawn.objects_sent += 1;
        return handle(command);
      };
      const setObject = viewer.set_object.bind(viewer);
      viewer.set_object = (path, object) => {
        drawn.objects_set += 1;
        return setObject(path, object);
      };
    },
  });
})();
"""
# True once the viewer has handled every command of the page and put every
# object it was sent in the scene
_ALL_DRAWN = """(commands) => {
  const drawn = window.__scilc_drawn;
  return drawn.handled === commands && drawn.objects_set === drawn.objects_sent;
}"""
# a render of the scene as it now is, shown: two animation frames later
_NEXT_FRAME = """() => new Promise((done) => {
  window.viewer.set_dirty();
  requestAnimationFrame(() => requestAnimationFrame(done));
})"""


def _commands_in(html_path: Path) -> int:
    """The commands a recording's page hands its viewer: each a fetch() of its
    own (msgpack in base64)."""
    return html_path.read_text().count('fetch("data:application/octet-binary;base64,')


def screenshot(html_path: Path, png_path: Path) -> list[str]:
    """Load the page, let it render, screenshot it; returns the errors it logged."""
    return screenshots([(html_path, png_path)])


def screenshots(pages: list[tuple[Path, Path]], wait_ms: int = 3000) -> list[str]:
    """screenshot() of several pages in one browser, each ``wait_ms`` after
    every object it holds is in the scene; the errors they logged."""
    from playwright.sync_api import sync_playwright

    errors = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM, args=CHROMIUM_ARGS
        )
        for html_path, png_path in pages:
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.on(
                "console",
                lambda m: errors.append(m.text) if m.type == "error" else None,
            )
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.add_init_script(_COUNT_WHAT_IS_DRAWN)
            page.goto(html_path.as_uri())
            page.wait_for_function(
                _ALL_DRAWN, arg=_commands_in(html_path), timeout=120_000
            )
            page.wait_for_timeout(wait_ms)  # the recording's animation runs in
            page.screenshot(path=str(png_path))
            page.close()
        browser.close()
    return errors


def pixels_near(picture: np.ndarray, rgba, tolerance=0.12) -> int:
    target = np.array([rgba.r(), rgba.g(), rgba.b()])
    return int(np.sum(np.all(np.abs(picture[..., :3] - target) < tolerance, axis=-1)))


@needs_browser
def test_recording_shows_the_arm_and_paths_and_logs_no_error(tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "package_map:meshcat")
    from pydrake.geometry import Meshcat, MeshcatParams

    settings = with_fields(Sim2Settings(), iterations=2, periods_s=[3.0, 2.5])
    _, trajectories = run_sim2(settings)

    empty_meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    empty_html = tmp_path / "empty.html"
    empty_html.write_text(empty_meshcat.StaticHtml())

    meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    html_path = tmp_path / "run.html"
    html = record_run(meshcat, drawing_of(settings), trajectories, html_path)
    assert html_path.read_text() == html
    assert "animation" in html.lower()
    for name, _, _ in LEGEND:  # labelled in the recording too
        assert meshcat.HasPath(f"legend/{name}"), name

    empty_errors = screenshot(empty_html, tmp_path / "empty.png")
    run_errors = screenshot(html_path, tmp_path / "run.png")
    assert run_errors == [], run_errors
    assert empty_errors == [], empty_errors

    empty = mpimg.imread(tmp_path / "empty.png")
    run = mpimg.imread(tmp_path / "run.png")
    assert empty.shape == run.shape
    changed = np.mean(np.any(np.abs(run[..., :3] - empty[..., :3]) > 0.05, axis=-1))
    assert changed > 0.02, (
        f"only {changed:.2%} of the pixels differ from an empty scene"
    )
    # The human's red circle and the green actual path are drawn; not in the empty scene.
    assert pixels_near(run, DESIRED_COLOR) > 50
    assert pixels_near(run, ACTUAL_COLOR) > 20
    assert pixels_near(empty, DESIRED_COLOR) == 0


def test_live_drawing_has_the_arm_and_the_force_arrow(monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "package_map:meshcat")
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    assert not meshcat.HasPath("force/tip")
    from scilc_drake.systems.visualization import ArmScene

    settings = with_fields(Sim2Settings(), iterations=2, periods_s=[1.0, 0.8])
    # The replay paces itself by the clock: on a clock that only sleeping
    # moves, each trial's replay lasts its period / speed, on any machine.
    clock = [0.0]
    replays = []  # (clock time the replay took, its frames per second)
    replay = ArmScene.replay

    def timed_replay(scene, arrays, iteration, speed=1.0):
        begun = clock[0]
        replay(scene, arrays, iteration, speed)
        replays.append((clock[0] - begun, scene.frames_per_second))

    with monkeypatch.context() as patch:
        patch.setattr(time, "perf_counter", lambda: clock[0])
        patch.setattr(
            time, "sleep", lambda seconds: clock.append(clock.pop() + seconds)
        )
        patch.setattr(ArmScene, "replay", timed_replay)
        drawn, _ = run_sim2(settings, meshcat=meshcat, meshcat_speed=2.0)
    assert len(replays) == 2
    for (took, frames_per_second), period in zip(replays, [1.0, 0.8], strict=True):
        # each trial replayed at 2x real time: its last frame one frame
        # interval before its end at the latest
        assert (period - 1 / frames_per_second) / 2 - 1e-9 <= took <= period / 2, took
    assert meshcat.HasPath("force/tip") and meshcat.HasPath("force/offset/shaft")
    assert meshcat.HasPath("visualizer/two_link_arm")
    assert meshcat.HasPath("paths/latest/actual") and meshcat.HasPath("paths/desired")
    for name, _, _ in LEGEND:  # the labels of what is drawn
        assert meshcat.HasPath(f"legend/{name}"), name
    # Drawing changes nothing that is simulated or learned (it replays the logs).
    plain, _ = run_sim2(settings)
    assert drawn == plain


@needs_browser
def test_panda_recording_draws_the_robot_meshes(tmp_path, monkeypatch):
    from scilc_drake.systems.robot import example_robot_data_folder

    if example_robot_data_folder() is None and not os.environ.get(
        "SCILC_REQUIRE_ROBOTS"
    ):
        pytest.skip("the 'robots' extra is not installed")
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "package_map:meshcat")
    from pydrake.geometry import Meshcat, MeshcatParams

    from scilc_drake.experiments.scenario_files import load_scenario

    settings = load_scenario("sim2", REPO / "scenarios" / "panda_circle.yaml")
    settings.iterations, settings.periods.listed_s = 1, [1.0]
    _, trajectories = run_sim2(settings)
    meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    html_path = tmp_path / "panda.html"
    record_run(meshcat, drawing_of(settings), trajectories, html_path)
    for link in ("panda_link0", "panda_link4", "panda_hand", "panda_leftfinger"):
        assert meshcat.HasPath(f"visualizer/panda/{link}"), link
    # The same scene with the robot hidden: what differs is the robot, drawn
    # with its meshes (an arm of lines would change a few hundred pixels).
    meshcat.SetProperty("visualizer", "visible", False)
    hidden_path = tmp_path / "hidden.html"
    hidden_path.write_text(meshcat.StaticHtml())
    assert screenshot(html_path, tmp_path / "panda.png") == []
    assert screenshot(hidden_path, tmp_path / "hidden.png") == []
    shown = mpimg.imread(tmp_path / "panda.png")[..., :3]
    hidden = mpimg.imread(tmp_path / "hidden.png")[..., :3]
    robot = np.any(np.abs(shown - hidden) > 0.05, axis=-1)
    assert robot.mean() > 0.01, f"the robot covers only {robot.mean():.2%} of the view"
    # shaded meshes: many grey levels where the robot is, not one line colour
    levels = np.unique(np.round(shown[robot].mean(axis=1), 2))
    assert levels.size > 30, levels.size
    assert pixels_near(shown, DESIRED_COLOR) > 20  # the human's circle is drawn too


def _robots_or_skip():
    from scilc_drake.systems.mesh_colours import missing_converter
    from scilc_drake.systems.robot import example_robot_data_folder

    installed = example_robot_data_folder() is not None
    if not (installed and missing_converter() is None) and not os.environ.get(
        "SCILC_REQUIRE_ROBOTS"
    ):
        pytest.skip("the 'robots' extra is not installed")


def _views_of_one_page(html_path: Path, steps: dict) -> tuple[dict, list[str]]:
    """Screenshots of one page (loaded once, and once every object it holds is
    in the scene): for each step, the JavaScript it runs in the page first
    (Meshcat's viewer.handle_command), then a picture of the next frame."""
    from playwright.sync_api import sync_playwright

    commands = _commands_in(html_path)
    errors, pictures = [], {}
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM, args=CHROMIUM_ARGS
        )
        page = browser.new_page(viewport={"width": 800, "height": 600})
        page.on(
            "console", lambda m: errors.append(m.text) if m.type == "error" else None
        )
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.add_init_script(_COUNT_WHAT_IS_DRAWN)
        page.goto(html_path.as_uri())
        page.wait_for_function(_ALL_DRAWN, arg=commands, timeout=120_000)
        for name, script in steps.items():
            if script:
                page.evaluate(script)
            page.evaluate(_NEXT_FRAME)
            png = html_path.parent / f"{name}.png"
            page.screenshot(path=str(png))
            pictures[name] = mpimg.imread(png)[..., :3]
        browser.close()
    return pictures, errors


def _visible(path: str, visible: bool) -> str:
    value = "true" if visible else "false"
    return (
        f"viewer.handle_command({{type: 'set_property', path: '/drake/{path}', "
        f"property: 'visible', value: {value}}})"
    )


@needs_browser
def test_panda_is_drawn_in_its_own_colours_where_the_grey_one_was(
    tmp_path, monkeypatch
):
    """The converted glTF meshes (white shells, dark grey joint caps: the
    .dae's diffuse 1, 0.9 and 0.25) against the .dae drawn as before (one
    grey, Drake's 0.9), the two arms at one posture in one page: the same
    silhouette; white that the grey never reaches, and dark caps that a glTF
    of one colour would not have."""
    _robots_or_skip()
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "package_map:meshcat")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizerParams
    from pydrake.geometry import MeshcatVisualizer as Visualizer
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from scilc_drake.experiments.scenario_files import load_scenario
    from scilc_drake.systems.robot import add_robot
    from scilc_drake.systems.visualization import ArmScene

    settings = load_scenario("sim2", REPO / "scenarios" / "panda_circle.yaml")
    q = np.array(settings.robot.start_joint_guess)
    meshcat = Meshcat(MeshcatParams(port=0, host="localhost"))
    ArmScene(meshcat, drawing_of(settings)).show(
        q, settings.task.start_point_m, np.zeros(3)
    )
    # the arm as before, under /drake/grey: its .dae meshes, unconverted
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_robot(plant, settings.robot)
    plant.Finalize()
    grey = Visualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(prefix="grey")
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    grey.ForcedPublish(grey.GetMyContextFromRoot(context))
    meshcat.SetProperty("grey", "visible", False)
    meshcat.SetCameraPose([0.95, -0.75, 0.75], [0.3, 0.0, 0.4])  # near the arm
    page = tmp_path / "panda.html"
    page.write_text(meshcat.StaticHtml())
    shown, errors = _views_of_one_page(
        page,
        {
            "coloured": None,
            "grey": _visible("visualizer", False) + ";" + _visible("grey", True),
            "hidden": _visible("grey", False),
        },
    )
    assert errors == [], errors
    robot = {
        name: np.any(np.abs(shown[name] - shown["hidden"]) > 0.05, axis=-1)
        for name in ("coloured", "grey")
    }
    overlap = np.sum(robot["coloured"] & robot["grey"]) / np.sum(
        robot["coloured"] | robot["grey"]
    )
    assert robot["grey"].mean() > 0.01 and overlap > 0.85, overlap
    white = {  # the shells' diffuse 1 and 0.9: above Drake's grey of 0.9
        name: np.mean(shown[name][robot[name]].min(axis=-1) > 0.93) for name in robot
    }
    assert white["coloured"] > 0.05 and white["grey"] < 0.005, white
    # the caps (diffuse 0.25): about 2 % of the arm's pixels, none in one colour
    dark = np.mean(shown["coloured"][robot["coloured"]].mean(axis=-1) < 0.5)
    assert dark > 0.01, dark


class _Keep:
    """`scilc sim2 --meshcat-keep` in a child process, its stderr read by a thread
    (so every wait on it is bounded)."""

    def __init__(self, out: Path, python_args: list[str], options=(), env=None):
        environment = {
            **os.environ,
            "DRAKE_ALLOW_NETWORK": "package_map:meshcat",
            **(env or {}),
        }
        self.process = subprocess.Popen(
            [sys.executable, *python_args, "sim2", "--meshcat-keep",
             "--meshcat-speed", "0", "--iterations", "1", "--out", str(out),
             "--quiet", *options],
            stderr=subprocess.PIPE, text=True, env=environment,
            # a runner that started us in the background ignores SIGINT, and a
            # child inherits that (Python then installs no KeyboardInterrupt)
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )  # fmt: skip
        self._lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stderr:
            self._lines.put(line)
        self._lines.put(None)  # end of file

    def line(self, timeout: float = 120) -> str | None:
        """The next line of stderr, None at its end."""
        try:
            return self._lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no line on stderr within {timeout} s") from None

    def rest(self, timeout: float = 20) -> str:
        """The rest of stderr, once the process has ended."""
        lines = []
        while (line := self.line(timeout)) is not None:
            lines.append(line)
        return "".join(lines)

    def exit_status(self, timeout: float = 20) -> int:
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"still running {timeout} s after Ctrl-C") from None

    def kill(self) -> None:
        self.process.kill()
        self.process.wait()


def test_meshcat_keep_serves_one_url_until_ctrl_c(tmp_path):
    with socket.socket() as probe:  # a free port
        probe.bind(("localhost", 0))
        port = probe.getsockname()[1]
    keep = _Keep(
        tmp_path / "o", ["-m", "scilc_drake.app.cli"], ["--meshcat-port", str(port)]
    )
    try:
        lines = [keep.line(), keep.line()]
        assert lines[0] == f"Meshcat: http://localhost:{port}\n", lines
        assert lines[1] == "Meshcat stays open; Ctrl-C ends it\n", lines
        with urllib.request.urlopen(f"http://localhost:{port}/", timeout=10) as page:
            assert page.status == 200  # the run is over, the scene still served
        keep.process.send_signal(signal.SIGINT)
        assert keep.exit_status() == 0
        rest = keep.rest()
        assert "Meshcat" not in rest and "Traceback" not in rest, rest  # one URL
        assert "interrupted" not in rest, rest
    finally:
        keep.kill()
    assert (tmp_path / "o" / "summary.json").is_file()


# The child's stderr, wrapped: the newline that ends the "stays open" line
# sends the process SIGINT, as a Ctrl-C pressed the moment the line shows.
# The Python handler runs right there, before print() returns: the earliest a
# reader of the line can interrupt, deterministically. (A test that reads the
# line and then sends SIGINT hits the same instant whenever the child's main
# thread loses the CPU just after writing it, as on a loaded CI runner.)
_CTRL_C_AS_THE_LINE_SHOWS = """
import os, signal, sys

class CtrlCAtTheLine:
    def __init__(self, stream):
        self._stream, self._armed = stream, False

    def write(self, text):
        written = self._stream.write(text)
        if self._armed and "\\n" in text:
            self._armed = False
            self._stream.flush()
            os.kill(os.getpid(), signal.SIGINT)
        self._armed = self._armed or "stays open" in text
        return written

    def __getattr__(self, name):
        return getattr(self._stream, name)

sys.stderr = CtrlCAtTheLine(sys.stderr)
from scilc_drake.app.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_meshcat_keep_ctrl_c_as_soon_as_it_says_so_ends_it_cleanly(tmp_path):
    # CI=true as on GitHub Actions and GitLab, where a CI run saw exit 130: the
    # variable is read by nothing the child runs; the instant of the Ctrl-C was
    # the cause, pinned here whatever the runner's environment.
    keep = _Keep(tmp_path / "o", ["-c", _CTRL_C_AS_THE_LINE_SHOWS], env={"CI": "true"})
    try:
        assert keep.line().startswith("Meshcat: http://localhost:")
        assert keep.line() == "Meshcat stays open; Ctrl-C ends it\n"
        status = keep.exit_status()
        rest = keep.rest()
    finally:
        keep.kill()
    # The run was over and saved: Ctrl-C ends the wait, not "an interrupted run"
    # (exit 130, "scilc: interrupted; resume with --resume DIR").
    assert (status, rest) == (0, "")
    assert (tmp_path / "o" / "summary.json").is_file()
