"""Meshcat drawing for Simulation II: the arm, the paths, the force, a recording.

Nothing here is part of the simulated diagram: every drawing is made from
logged trials by an :class:`ArmScene` (its own plant, scene graph and
MeshcatVisualizer), so visualisation cannot change what is simulated or
learned (a visualizer's periodic publish events inside the simulated diagram
would cut the integrator's steps and so move the numbers).

Live (``scilc sim2 --meshcat``): after each trial, the arm (its URDF's visual
geometry: the Panda's meshes in their own colours, see
:mod:`scilc_drake.systems.mesh_colours`; the paper arm's cylinders), the
human's desired path, the trial's reference X_r and actual path X and the
force F_h as an arrow, the motion replayed at ``--meshcat-speed`` x real
time, and a legend naming each colour (:func:`draw_legend`). Task vectors
(2-D or 3-D) become world points through the scenario's task space.

The paper's arm in its x-z plane is shown in Meshcat's 2-D mode, looking at the
plane from -y (lines drawn nearer the viewer so the arm does not hide them);
any other arm or task in 3-D, the camera looking at the desired path.

Recording (``--record FILE.html``): after the run, the logged joint angles and
forces are replayed into one Meshcat animation, trial after trial on one time
axis (each trial starts where the previous one ended), with each trial's paths
visible only during that trial, and saved as a self-contained HTML file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from scilc_drake.core.results import iteration_key, iterations_in, write_text
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import TaskPath
from scilc_drake.systems.robot import RobotSpec, add_robot

DESIRED_COLOR = Rgba(0.85, 0.1, 0.1, 1.0)  # the paper draws X_d in red
REFERENCE_COLOR = Rgba(0.2, 0.4, 0.95, 1.0)
ACTUAL_COLOR = Rgba(0.1, 0.65, 0.2, 1.0)
FORCE_COLOR = Rgba(0.6, 0.1, 0.7, 1.0)
# The paper's X-Y plane is the world x-z plane; the 2-D view looks at it from -y.
VIEW_BOUNDS_M = dict(xmin=-1.2, xmax=2.0, ymin=-0.8, ymax=2.4)
# A 3-D camera's position, from the point it looks at (world, m).
CAMERA_OFFSET_M = (0.9, -0.75, 0.45)
# The legend's lines, top to bottom: (Meshcat path under legend/, text, colour).
LEGEND = (
    ("desired", "X_d  desired path", DESIRED_COLOR),
    ("reference", "X_r  reference", REFERENCE_COLOR),
    ("actual", "X  actual path", ACTUAL_COLOR),
    ("force", "F_h  human force", FORCE_COLOR),
)


@dataclass(frozen=True)
class SceneView:
    """How task vectors are drawn: the task space, the 2-D mode, the arrow scale.

    Args:
        task: the task space (task vector -> world point).
        planar: Meshcat's 2-D mode looking from -y (the paper's x-z plane);
            lines and the arrow are then moved towards the viewer.
        force_scale_m_per_n: the force arrow's length per newton.
        camera_target_m: where a 3-D camera looks (world), or None.
    """

    task: TaskSpace = field(default_factory=TaskSpace)
    planar: bool = True
    force_scale_m_per_n: float = 10.0
    camera_target_m: tuple[float, float, float] | None = None

    def world_points(self, task_points, lift_m: float = 0.0) -> np.ndarray:
        """(k, n) task points -> (3, k) world vertices (moved towards -y when planar)."""
        world = self.task.to_world(np.atleast_2d(task_points))
        if self.planar:
            world[:, 1] -= lift_m
        return world.T


@dataclass(frozen=True)
class ArmDrawing:
    """What an :class:`ArmScene` draws: the arm, the task space and the
    human's desired path (a Simulation II scenario's blocks, passed in by the
    caller: this module reads no scenario).

    Args:
        robot: the arm (its URDF/SDF and how it is loaded).
        task_space: task vector -> world point.
        desired_path: the human's desired path X_d (``position(times)`` ->
            (k, n) task points).
        desired_period_s: Td, the desired path's period.
        force_arrow_m_per_n: the force arrow's length per newton (the
            scenario's ``visualization`` block).
    """

    robot: RobotSpec
    task_space: TaskSpace
    desired_path: TaskPath
    desired_period_s: float
    force_arrow_m_per_n: float = 10.0


def scene_view(drawing: ArmDrawing) -> SceneView:
    """The view of a drawing: 2-D for the paper's arm in x-z."""
    planar = drawing.task_space.axes == "xz" and not drawing.robot.model
    times = np.linspace(0.0, drawing.desired_period_s, 50)
    target = drawing.task_space.to_world(
        drawing.desired_path.position(times).mean(axis=0)
    )
    return SceneView(
        drawing.task_space,
        planar,
        drawing.force_arrow_m_per_n,
        tuple(target.tolist()),
    )


def add_arm_visualization(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    meshcat: Meshcat,
    view: SceneView | TaskSpace | None = None,
    publish_period_s=1 / 30,
) -> MeshcatVisualizer:
    """A MeshcatVisualizer for the arm (illustration geometry), and the view."""
    if view is None or isinstance(view, TaskSpace):
        view = SceneView(view or TaskSpace())
    set_view(meshcat, view)
    return MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(publish_period=publish_period_s),
    )


def set_view(meshcat: Meshcat, view: SceneView) -> None:
    if view.planar:
        meshcat.Set2dRenderMode(**VIEW_BOUNDS_M)
        return
    if view.camera_target_m is not None:
        target = np.asarray(view.camera_target_m)
        meshcat.SetCameraPose(target + np.asarray(CAMERA_OFFSET_M), target)


def _facing_the_viewer(view: SceneView) -> RotationMatrix:
    """The legend's orientation: its -y towards the camera, its z up as the
    viewer sees it (the 2-D view looks from -y: no turn)."""
    if view.planar or view.camera_target_m is None:
        return RotationMatrix()
    towards_camera = np.asarray(CAMERA_OFFSET_M) / np.linalg.norm(CAMERA_OFFSET_M)
    up = np.array([0.0, 0.0, 1.0]) - towards_camera[2] * towards_camera
    up /= np.linalg.norm(up)
    y = -towards_camera
    return RotationMatrix(np.column_stack([np.cross(y, up), y, up]))


def draw_legend(meshcat: Meshcat, path_points: np.ndarray, view: SceneView) -> None:
    """Labels of the drawn paths and the force arrow, beside the desired path.

    A column of text quads (:mod:`scilc_drake.systems.meshcat_labels`) under
    ``legend/``: what each colour is. It faces the camera the view sets,
    right of and level with the top of ``path_points`` ((3, k) world points
    of the desired path) as the viewer sees them; a line is about 20 pixels
    high in an 800 x 600 view (the 2-D view's bounds, or the 3-D camera's
    distance). Drawn from outside the simulated diagram, as the rest.
    """
    from scilc_drake.systems.meshcat_labels import label_mesh

    rotation = _facing_the_viewer(view)
    right, _, up = rotation.matrix().T
    if view.planar or view.camera_target_m is None:
        height = 0.1
    else:
        height = 0.05 * float(np.linalg.norm(CAMERA_OFFSET_M))
    centre = path_points.mean(axis=1)
    offsets = path_points - centre[:, None]
    corner = centre + right * (np.max(right @ offsets) + 0.5 * height)
    corner = corner + up * (np.max(up @ offsets) - height)
    if view.planar:
        corner[1] -= 0.4  # in front of the lines and the arrow
    meshcat.SetTransform("legend", RigidTransform(rotation, corner))
    for k, (name, text, colour) in enumerate(LEGEND):
        mesh, _ = label_mesh(text, colour, height)
        meshcat.SetObject(f"legend/{name}", mesh)
        meshcat.SetTransform(
            f"legend/{name}", RigidTransform([0.0, 0.0, -1.25 * height * k])
        )


def draw_desired_path(
    meshcat: Meshcat,
    desired_path,
    desired_period_s: float,
    view: SceneView | None = None,
) -> None:
    view = view or SceneView()
    times = np.linspace(0, desired_period_s, 200)
    meshcat.SetLine(
        "paths/desired",
        view.world_points(desired_path.position(times), 0.3),
        3.0,
        DESIRED_COLOR,
    )


def draw_trial_paths(
    meshcat: Meshcat,
    prefix: str,
    reference: np.ndarray,
    actual: np.ndarray,
    view: SceneView | None = None,
) -> None:
    """Lines of one trial's reference X_r and actual path X."""
    view = view or SceneView()
    meshcat.SetLine(
        f"{prefix}/reference", view.world_points(reference, 0.25), 2.0, REFERENCE_COLOR
    )
    meshcat.SetLine(
        f"{prefix}/actual", view.world_points(actual, 0.3), 2.0, ACTUAL_COLOR
    )


def _add_force_arrow(meshcat: Meshcat) -> None:
    # /force: at X, z axis along F. /force/offset: half the length up the z axis.
    # /force/offset/shaft: a unit-length cylinder scaled to the arrow's length.
    meshcat.SetObject("force/offset/shaft", Cylinder(0.015, 1.0), FORCE_COLOR)
    meshcat.SetObject("force/tip", Sphere(0.03), FORCE_COLOR)


def _force_arrow_poses(position, force, view: SceneView):
    """(pose of /force, length) for an arrow from X along F_h."""
    force = view.task.to_world(force)
    magnitude = np.linalg.norm(force)
    length = max(view.force_scale_m_per_n * magnitude, 1e-6)
    direction = force / magnitude if magnitude > 0 else np.array([0, 0, 1.0])
    rotation = RotationMatrix.MakeFromOneVector(direction, 2)
    origin = view.world_points(position, 0.35)[:, 0]
    return RigidTransform(rotation, origin), length


def set_force_arrow(
    meshcat: Meshcat,
    position,
    force,
    time_in_recording=None,
    view: SceneView | None = None,
) -> None:
    pose, length = _force_arrow_poses(position, force, view or SceneView())
    meshcat.SetTransform("force", pose, time_in_recording)
    meshcat.SetTransform(
        "force/offset", RigidTransform([0, 0, length / 2]), time_in_recording
    )
    meshcat.SetProperty(
        "force/offset/shaft", "scale", [1.0, 1.0, length], time_in_recording
    )
    meshcat.SetTransform("force/tip", RigidTransform([0, 0, length]), time_in_recording)


class ArmScene:
    """The arm, its paths and the force arrow in Meshcat, drawn from logged data.

    A diagram of its own (plant + scene graph + MeshcatVisualizer, from the
    scenario's robot): nothing here is part of the simulated diagram, so
    drawing cannot change what is simulated or learned.

    Args:
        meshcat: where to draw (its scene is replaced).
        drawing: the arm, the task space, the desired path and Td.
        frames_per_second: the frame rate of replays and recordings.
    """

    def __init__(
        self, meshcat: Meshcat, drawing: ArmDrawing, frames_per_second: float = 30.0
    ):
        meshcat.Delete()
        self.meshcat = meshcat
        self.view = scene_view(drawing)
        self.frames_per_second = frames_per_second
        builder = DiagramBuilder()
        self.plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_robot(self.plant, drawing.robot, coloured_meshes=True)
        self.plant.Finalize()
        self.visualizer = add_arm_visualization(
            builder, scene_graph, meshcat, self.view, 1.0 / frames_per_second
        )
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self._visualizer_context = self.visualizer.GetMyContextFromRoot(self.context)
        draw_desired_path(
            meshcat, drawing.desired_path, drawing.desired_period_s, self.view
        )
        _add_force_arrow(meshcat)
        times = np.linspace(0, drawing.desired_period_s, 200)
        draw_legend(
            meshcat,
            self.view.world_points(drawing.desired_path.position(times)),
            self.view,
        )

    def frame_indices(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(frame times, index of the logged sample shown at each) for one trial."""
        frame_times = np.arange(0.0, times[-1], 1.0 / self.frames_per_second)
        indices = np.minimum(np.searchsorted(times, frame_times), len(times) - 1)
        return frame_times, indices

    def show(self, q, X, F, time_in_recording=None) -> None:
        """One frame: the arm at joint angles q, the force F_h at X."""
        self.plant.SetPositions(self._plant_context, q)
        if time_in_recording is not None:
            self.context.SetTime(time_in_recording)
        self.visualizer.ForcedPublish(self._visualizer_context)
        set_force_arrow(self.meshcat, X, F, time_in_recording, self.view)

    def replay(self, arrays: dict, iteration: int, speed: float = 1.0) -> None:
        """Draw one logged trial's paths and replay its motion at ``speed`` x real time.

        ``speed`` 0 shows the trial's last frame only.
        """
        import time

        times = arrays[iteration_key("time", iteration)]
        q, X, F = (arrays[iteration_key(name, iteration)] for name in ("q", "X", "F_h"))
        draw_trial_paths(
            self.meshcat,
            "paths/latest",
            arrays[iteration_key("X_r", iteration)],
            X,
            self.view,
        )
        if speed <= 0:
            self.show(q[-1], X[-1], F[-1])
            return
        started = time.perf_counter()
        for frame_time, index in zip(*self.frame_indices(times), strict=True):
            delay = frame_time / speed - (time.perf_counter() - started)
            if delay > 0:
                time.sleep(delay)
            self.show(q[index], X[index], F[index])


def record_run(
    meshcat: Meshcat,
    drawing: ArmDrawing,
    trajectories: dict,
    html_path: Path | str | None = None,
    frames_per_second: float = 20.0,
) -> str:
    """Replay a Simulation II run into one Meshcat recording; returns its HTML.

    Args:
        meshcat: the Meshcat to record in (its scene is replaced).
        drawing: the arm, the task space, the desired path and Td.
        trajectories: the run's trajectories (``time_007``, ``q_007``, ...).
        html_path: where to save the self-contained HTML (atomically), or None.
        frames_per_second: the recording's frame rate.
    """
    scene = ArmScene(meshcat, drawing, frames_per_second)
    iterations = iterations_in(trajectories)
    for i in iterations:
        prefix = f"paths/trial_{i:03d}"
        draw_trial_paths(
            meshcat,
            prefix,
            trajectories[iteration_key("X_r", i)],
            trajectories[iteration_key("X", i)],
            scene.view,
        )
        meshcat.SetProperty(prefix, "visible", False)

    scene.visualizer.StartRecording(set_transforms_while_recording=False)
    # A property track holds its first key before it: every trial's path gets
    # an explicit 'hidden' key at t = 0 so only the running trial's shows.
    for i in iterations[1:]:
        meshcat.SetProperty(f"paths/trial_{i:03d}", "visible", False, 0.0)
    offset_s = 0.0
    for i in iterations:
        times = trajectories[iteration_key("time", i)]
        q, X, F = (trajectories[iteration_key(name, i)] for name in ("q", "X", "F_h"))
        prefix = f"paths/trial_{i:03d}"
        meshcat.SetProperty(prefix, "visible", True, offset_s)
        for t, index in zip(*scene.frame_indices(times), strict=True):
            scene.show(q[index], X[index], F[index], offset_s + t)
        offset_s += times[-1]
        if i != iterations[-1]:
            meshcat.SetProperty(prefix, "visible", False, offset_s)
    scene.visualizer.StopRecording()
    scene.visualizer.PublishRecording()
    html = meshcat.StaticHtml()
    if html_path is not None:
        write_text(Path(html_path), html)
    return html
