"""A robosuite task as the rest of AnchorDream sees it: the robot base frame, object poses.

AnchorDream works in the robot base frame (``panda_link0``); robosuite works in its world,
where the Panda's base sits on a mount (at (-0.56, 0, 0.912) in Lift and Stack, (-0.5, -0.1,
0.912) in PickPlace). :func:`base_pose` gives ``T_world_base``; every pose this plugin hands
out is in the base frame.

robosuite is imported here, lazily, with images in the OpenCV convention (rows top-down):
its default (OpenGL) delivers them upside down.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from anchordream.errors import AnchorDreamError

#: AnchorDream's Panda joint names <- robosuite's (same order, same zero)
ARM_JOINTS = [f"robot0_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["gripper0_right_finger_joint1", "gripper0_right_finger_joint2"]
BASE_BODY = "robot0_link0"
CONTROL_FREQ = 20


@dataclass(frozen=True)
class TaskSpec:
    """What the plugin knows of one robosuite task.

    ``objects``: AnchorDream key-state object -> robosuite body (whose free joint is moved);
    the i-th grasp is ``object<i>``, the i-th release ``target<i>`` (the segment operator's
    names). ``movable``: the key-state objects whose sim body can be placed anew; a target
    that is a fixture (a bin) is not moved, and expansion must leave it where it is.
    """

    env_name: str
    text: str
    objects: dict[str, str]
    movable: tuple[str, ...]
    kwargs: dict = field(default_factory=dict)


TASKS = {
    "Lift": TaskSpec("Lift", "lift the red cube", {"object0": "cube_main"}, ("object0",)),
    "Stack": TaskSpec("Stack", "stack the red cube on the green cube",
                      {"object0": "cubeA_main", "target0": "cubeB_main"}, ("object0", "target0")),
    "PickPlaceCan": TaskSpec("PickPlaceCan", "put the can in its bin",
                             {"object0": "Can_main"}, ("object0",)),
}


def task_spec(name: str) -> TaskSpec:
    if name not in TASKS:
        raise AnchorDreamError(f"unknown robosuite task {name!r}; choose one of {', '.join(TASKS)}")
    return TASKS[name]


def import_robosuite():
    # robosuite imports mujoco, which binds its GL platform then; and once Mesa's llvmpipe has
    # drawn in the process, a later import of triton (torch's, through the LeRobot writer's
    # torchvision) kills it: the project's GL selection sets both in order, as for our renderers
    from anchordream.gl import select_gl_backend

    select_gl_backend()
    try:
        from robosuite import macros
    except ImportError as exc:
        raise AnchorDreamError(f"robosuite is not importable ({exc}); install it with "
                               "`pip install --no-deps robosuite==1.5.2` (make setup does)") from None
    macros.IMAGE_CONVENTION = "opencv"
    import robosuite

    from .gl_context import bind_render_contexts

    bind_render_contexts()
    return robosuite


def controller_config(kind: str) -> dict:
    """robosuite's Panda controller: ``osc`` (its default, delta end-effector pose) or
    ``joint`` (absolute joint positions, what the evaluator replays trajectories with)."""
    from robosuite.controllers import load_composite_controller_config

    config = load_composite_controller_config(robot="Panda")
    if kind == "joint":
        arm = config["body_parts"]["right"] if "right" in config["body_parts"] else config["body_parts"]["arms"]["right"]
        gripper = arm.get("gripper", {"type": "GRIP"})
        arm.clear()
        arm.update({"type": "JOINT_POSITION", "input_type": "absolute", "input_max": 1, "input_min": -1,
                    "output_max": 0.05, "output_min": -0.05, "kp": 150, "damping_ratio": 1,
                    "impedance_mode": "fixed", "kp_limits": [0, 300], "damping_ratio_limits": [0, 10],
                    "qpos_limits": None, "interpolation": None, "ramp_ratio": 0.2, "gripper": gripper})
    elif kind != "osc":
        raise AnchorDreamError(f"unknown controller {kind!r}; use osc or joint")
    return config


#: the table top's centre in robosuite's world for the tasks whose objects a placement range moves
#: (Lift's and Stack's ``table_offset``: a 0.8 m table)
TABLE_CENTRE = {"Lift": (0.0, 0.0, 0.8), "Stack": (0.0, 0.0, 0.8)}
#: robosuite's own placement ranges (half widths, metres) of those tasks
DEFAULT_PLACEMENT = {"Lift": 0.03, "Stack": 0.08}


def placement_sampler(task: str, half_range: float):
    """robosuite's ``UniformRandomSampler`` placing the task's objects within +-``half_range`` of
    the table centre (x and y), any yaw: the task's own sampler with a wider (or narrower) range."""
    if task not in TABLE_CENTRE:
        raise AnchorDreamError(f"a placement range is for {', '.join(TABLE_CENTRE)}; {task} places its "
                               "objects in bins")
    if not 0 < half_range <= 0.3:
        raise AnchorDreamError(f"placement range {half_range} m must be in (0, 0.3]: half the table's side")
    import_robosuite()
    from robosuite.utils.placement_samplers import UniformRandomSampler

    return UniformRandomSampler(name="ObjectSampler", x_range=[-half_range, half_range],
                                y_range=[-half_range, half_range], rotation=None,
                                ensure_object_boundary_in_range=False, ensure_valid_placement=True,
                                reference_pos=TABLE_CENTRE[task], z_offset=0.01)


def make_env(task: str, *, cameras: list[str] = (), width: int = 128, height: int = 128,
             controller: str = "osc", segmentation: bool = False, seed: int | None = None,
             placement_range: float | None = None):
    """A robosuite environment of ``task`` with a Panda, rendering ``cameras`` offscreen;
    ``seed`` makes its resets (object placement, the arm's initial noise) repeatable;
    ``placement_range`` (metres) widens where its resets place the objects (:func:`placement_sampler`)."""
    suite = import_robosuite()
    spec = task_spec(task)
    kwargs = dict(robots="Panda", controller_configs=controller_config(controller), has_renderer=False,
                  has_offscreen_renderer=bool(cameras), use_camera_obs=bool(cameras),
                  control_freq=CONTROL_FREQ, ignore_done=True, reward_shaping=False, seed=seed, **spec.kwargs)
    if placement_range is not None:
        kwargs["placement_initializer"] = placement_sampler(task, placement_range)
    if cameras:
        kwargs.update(camera_names=list(cameras), camera_heights=height, camera_widths=width)
        if segmentation:
            kwargs.update(camera_segmentations="element")
    return suite.make(spec.env_name, **kwargs)


def seed_scene(env, seed: int) -> None:
    """Make ``env``'s next reset draw the scene of ``seed``: numpy's global seed and, in place,
    the generators robosuite 1.5 really draws from: the env's ``rng`` (the cube's size, the
    arm's initial noise, the task's own placement sampler) and a placement sampler's own
    (:func:`placement_sampler` makes one with a fresh, unseeded generator)."""
    np.random.seed(seed)
    sources = [getattr(env, "rng", None), getattr(getattr(env, "placement_initializer", None), "rng", None)]
    seen: list = []
    for i, rng in enumerate(sources):
        if isinstance(rng, np.random.Generator) and not any(rng is r for r in seen):
            rng.bit_generator.state = np.random.default_rng([seed, i]).bit_generator.state
            seen.append(rng)


def observe(env) -> dict:
    """The env's observations of its current state, drawn afresh (each in the env's own GL
    context: :mod:`anchordream_robosuite.gl_context`)."""
    return env._get_observations(force_update=True)


def _body_pose(env, body: str) -> np.ndarray:
    model, data = env.sim.model._model, env.sim.data._data
    i = model.body(body).id
    T = np.eye(4)
    T[:3, :3] = data.xmat[i].reshape(3, 3)
    T[:3, 3] = data.xpos[i]
    return T


def base_pose(env) -> np.ndarray:
    """``T_world_base``: the Panda's ``link0`` in robosuite's world."""
    return _body_pose(env, BASE_BODY)


def table_height(task: str) -> float:
    """The task's table plane (z, metres) in the Panda's base frame, for the feasibility check."""
    env = make_env(task)
    env.reset()
    top = float(env.table_offset[2]) if hasattr(env, "table_offset") else float(env.bin1_pos[2])
    z = top - float(base_pose(env)[2, 3])
    env.close()
    return float(np.round(z, 4))


def to_base(env, T_world: np.ndarray) -> np.ndarray:
    return np.linalg.inv(base_pose(env)) @ T_world


def object_poses(env, task: str) -> dict[str, np.ndarray]:
    """Every key-state object's sim body pose (4x4, base frame), by key-state object name."""
    return {key: to_base(env, _body_pose(env, body)) for key, body in task_spec(task).objects.items()}


def place_object(env, body: str, T_base_object: np.ndarray) -> None:
    """Put ``body`` (a free body) at a base-frame pose, at rest."""
    from scipy.spatial.transform import Rotation

    model, data = env.sim.model._model, env.sim.data._data
    jnt = model.body(body).jntadr[0]
    if jnt < 0 or model.jnt_type[jnt] != 0:  # mjJNT_FREE
        raise AnchorDreamError(f"robosuite body {body!r} has no free joint; it cannot be moved")
    T = base_pose(env) @ T_base_object
    qadr, vadr = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    data.qpos[qadr:qadr + 7] = [*T[:3, 3], w, x, y, z]
    data.qvel[vadr:vadr + 6] = 0
    env.sim.forward()


def robot_state(obs: dict) -> tuple[np.ndarray, float]:
    """Arm joints (7,) and gripper opening in metres (the two finger joints' spread)."""
    fingers = np.asarray(obs["robot0_gripper_qpos"], dtype=np.float64)
    return np.asarray(obs["robot0_joint_pos"], dtype=np.float64), float(np.abs(fingers).sum())
