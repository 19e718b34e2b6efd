"""Meshcat drawing for Simulation II: the arm, the paths, the force, a recording.

Live (``scilc sim2 --meshcat``): a MeshcatVisualizer in the diagram draws the arm
while it moves and a ForceArrowVisualizer the force F_h as an arrow; after each
trial the human's desired circle, the trial's reference X_r and actual path X
are drawn as lines.

Recording (``--record FILE.html``): after the run, the logged joint angles and
forces are replayed into one Meshcat animation, trial after trial on one time
axis (each trial starts where the previous one ended), with each trial's paths
visible only during that trial, and saved as a self-contained HTML file.
"""

from __future__ import annotations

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
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from scilc_drake.arm import add_arm, plane_to_world

DESIRED_COLOR = Rgba(0.85, 0.1, 0.1, 1.0)  # the paper draws X_d in red
REFERENCE_COLOR = Rgba(0.2, 0.4, 0.95, 1.0)
ACTUAL_COLOR = Rgba(0.1, 0.65, 0.2, 1.0)
FORCE_COLOR = Rgba(0.6, 0.1, 0.7, 1.0)
FORCE_SCALE_M_PER_N = 10.0  # arrow length per newton
# The paper's X-Y plane is the world x-z plane; the 2-D view looks at it from -y.
VIEW_BOUNDS_M = dict(xmin=-1.2, xmax=2.0, ymin=-0.8, ymax=2.4)


def add_arm_visualization(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    meshcat: Meshcat,
    publish_period_s=1 / 30,
) -> MeshcatVisualizer:
    """A MeshcatVisualizer for the arm, and the 2-D view of the task plane."""
    meshcat.Set2dRenderMode(**VIEW_BOUNDS_M)
    return MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(publish_period=publish_period_s),
    )


class ForceArrowVisualizer(LeafSystem):
    """Draws F_h as an arrow at the end effector in Meshcat, live.

    .. pydrake_system::

        name: ForceArrowVisualizer
        input_ports:
        - interaction_force
        - estimated_state

    Args:
        meshcat: where to draw.
        kinematics: the arm's kinematics (X from the state).
        publish_period_s: how often the arrow moves.
    """

    def __init__(self, meshcat: Meshcat, kinematics, publish_period_s: float = 1 / 30):
        super().__init__()
        self._meshcat = meshcat
        self._kinematics = kinematics
        self._force_port = self.DeclareVectorInputPort("interaction_force", 2)
        self._state_port = self.DeclareVectorInputPort(
            "estimated_state", kinematics.plant.num_multibody_states()
        )
        _add_force_arrow(meshcat)
        self.DeclarePeriodicPublishEvent(publish_period_s, 0.0, self._draw)

    def _draw(self, context) -> None:
        position, _, _ = self._kinematics.motion(self._state_port.Eval(context))
        set_force_arrow(self._meshcat, position, self._force_port.Eval(context))


def _path_vertices(points_2d: np.ndarray, lift_m: float) -> np.ndarray:
    """(n, 2) plane points -> (3, n) world vertices, moved toward the viewer (-y).

    The actual path is drawn nearest, then the reference, then the desired path.
    """
    points_2d = np.asarray(points_2d)
    return np.vstack(
        [points_2d[:, 0], np.full(len(points_2d), -lift_m), points_2d[:, 1]]
    )


def draw_desired_path(meshcat: Meshcat, desired_path, desired_period_s: float) -> None:
    times = np.linspace(0, desired_period_s, 200)
    meshcat.SetLine(
        "paths/desired",
        _path_vertices(desired_path.position(times), 0.3),
        3.0,
        DESIRED_COLOR,
    )


def draw_trial_paths(
    meshcat: Meshcat, prefix: str, reference: np.ndarray, actual: np.ndarray
) -> None:
    """Lines of one trial's reference X_r and actual path X."""
    meshcat.SetLine(
        f"{prefix}/reference", _path_vertices(reference, 0.25), 2.0, REFERENCE_COLOR
    )
    meshcat.SetLine(f"{prefix}/actual", _path_vertices(actual, 0.3), 2.0, ACTUAL_COLOR)


def _add_force_arrow(meshcat: Meshcat) -> None:
    # /force: at X, z axis along F. /force/offset: half the length up the z axis.
    # /force/offset/shaft: a unit-length cylinder scaled to the arrow's length.
    meshcat.SetObject("force/offset/shaft", Cylinder(0.015, 1.0), FORCE_COLOR)
    meshcat.SetObject("force/tip", Sphere(0.03), FORCE_COLOR)


def _force_arrow_poses(position_2d, force_2d):
    """(pose of /force, length) for an arrow from X along F_h."""
    force = plane_to_world(force_2d)
    length = max(FORCE_SCALE_M_PER_N * np.linalg.norm(force), 1e-6)
    direction = (
        force / np.linalg.norm(force)
        if np.linalg.norm(force) > 0
        else np.array([0, 0, 1.0])
    )
    rotation = RotationMatrix.MakeFromOneVector(direction, 2)
    origin = plane_to_world(position_2d) + np.array([0.0, -0.35, 0.0])
    return RigidTransform(rotation, origin), length


def set_force_arrow(
    meshcat: Meshcat, position_2d, force_2d, time_in_recording=None
) -> None:
    pose, length = _force_arrow_poses(position_2d, force_2d)
    meshcat.SetTransform("force", pose, time_in_recording)
    meshcat.SetTransform(
        "force/offset", RigidTransform([0, 0, length / 2]), time_in_recording
    )
    meshcat.SetProperty(
        "force/offset/shaft", "scale", [1.0, 1.0, length], time_in_recording
    )
    meshcat.SetTransform("force/tip", RigidTransform([0, 0, length]), time_in_recording)


def record_run(
    meshcat: Meshcat,
    settings,
    trajectories: dict,
    html_path: Path | str | None = None,
    frames_per_second: float = 20.0,
) -> str:
    """Replay a Simulation II run into one Meshcat recording; returns its HTML.

    Args:
        meshcat: the Meshcat to record in (its scene is replaced).
        settings: the run's Sim2Settings (URDF, desired path, Td).
        trajectories: the run's trajectories (``time_007``, ``q_007``, ...).
        html_path: where to save the self-contained HTML (atomically), or None.
        frames_per_second: the recording's frame rate.
    """
    from scilc_drake.results import write_text

    meshcat.Delete()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_arm(plant, settings.urdf, end_effector_frame=settings.end_effector_frame)
    plant.Finalize()
    visualizer = add_arm_visualization(
        builder, scene_graph, meshcat, 1.0 / frames_per_second
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    draw_desired_path(meshcat, settings.human_path, settings.desired_period_s)
    _add_force_arrow(meshcat)

    iterations = sorted(
        int(key.split("_")[1]) for key in trajectories if key.startswith("time_")
    )
    for i in iterations:
        draw_trial_paths(
            meshcat,
            f"paths/trial_{i:03d}",
            trajectories[f"X_r_{i:03d}"],
            trajectories[f"X_{i:03d}"],
        )
        meshcat.SetProperty(f"paths/trial_{i:03d}", "visible", False)

    visualizer.StartRecording(set_transforms_while_recording=False)
    # A property track holds its first key before it: every trial's path gets
    # an explicit 'hidden' key at t = 0 so only the running trial's shows.
    for i in iterations[1:]:
        meshcat.SetProperty(f"paths/trial_{i:03d}", "visible", False, 0.0)
    offset_s = 0.0
    for i in iterations:
        times = trajectories[f"time_{i:03d}"]
        q, X, F = (trajectories[f"{name}_{i:03d}"] for name in ("q", "X", "F_h"))
        frame_times = np.arange(0.0, times[-1], 1.0 / frames_per_second)
        prefix = f"paths/trial_{i:03d}"
        meshcat.SetProperty(prefix, "visible", True, offset_s)
        for t in frame_times:
            index = min(np.searchsorted(times, t), len(times) - 1)
            plant.SetPositions(plant_context, q[index])
            context.SetTime(offset_s + t)
            visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(context))
            set_force_arrow(meshcat, X[index], F[index], offset_s + t)
        offset_s += times[-1]
        if i != iterations[-1]:
            meshcat.SetProperty(prefix, "visible", False, offset_s)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    html = meshcat.StaticHtml()
    if html_path is not None:
        write_text(Path(html_path), html)
    return html
