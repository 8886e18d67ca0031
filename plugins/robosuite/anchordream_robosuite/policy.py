"""Roll out a LeRobot policy checkpoint in a robosuite task: successes and videos.

``python -m anchordream_robosuite.policy runs/act --task Lift --episodes 50 --seed-start 10000
--placement-range 0.1 --videos 3 --out eval/act`` loads the checkpoint ``lerobot-train`` wrote
(``<output_dir>``, ``<output_dir>/checkpoints/last`` or ``.../checkpoints/<step>/pretrained_model``;
a folder of checkpoints resolves to its highest step), rolls it out once per seed, prints the
success rate and writes ``<out>/rollouts.json`` and ``<out>/seed_<seed>.mp4`` for the first
``--videos`` episodes. :func:`rollout` is the same from Python.

The conventions are those of the 5 fps datasets the policy was trained on (state and images as
``record --every 4`` writes them; the action as :mod:`.replay`'s ``lerobot/``, not the
recorder's OSC deltas):

- Rate: one policy step every ``CONTROL_FREQ // fps`` of robosuite's 20 Hz control steps
  (``fps`` 5 by default: every 4th step; ``fps=None`` reads it from the training dataset's
  ``meta/info.json`` when the checkpoint's ``train_config.json`` names one that is there).
- Observation: ``observation.state`` (1, 8) float32: the 7 Panda joints (rad) and the gripper
  opening (metres, the two finger joints' spread: :func:`.scene.robot_state`);
  ``observation.images.<camera>`` (1, 3, H, W) float32 in [0, 1], robosuite's camera drawn
  upright (the plugin's OpenCV image convention) at the size the checkpoint's input features
  name; ``task``: the task's text (:func:`.scene.task_spec`). The checkpoint's preprocessor
  normalises it, ``select_action`` acts, its postprocessor unnormalises the action.
- Action: 8 absolute targets, the next frame's 7 joints and gripper opening (the state's
  units). The joints are commanded to robosuite's joint position controller interpolated
  linearly over the policy step's control steps, from the last commanded target (the first
  from the joints the episode starts with) to the new one; the gripper closes (+1) while the
  target opening is below ``gripper_threshold`` and opens (-1) otherwise. The threshold's
  default is the middle of the action's gripper element between its min and max in the
  checkpoint's dataset statistics (the normalizer's state, ``policy_*processor_step_*.safetensors``).
- Initial state: as :func:`.record.run_episode` starts a demo: the scene of the episode's seed
  (:func:`.scene.seed_scene`, robosuite's own generators seeded), ``env.reset()``, then the
  gripper opened over :data:`.record.OPEN_STEPS` control steps holding the joints; a seed gives
  one scene, every time. Pass seeds the recorder did not use (10000, 10001, ...); a recorded
  demo's scene is also its ``states[0]``, which :func:`run_episode` can restore. Per episode also ``torch.manual_seed(seed)`` and ``policy.reset()``, so
  a rollout repeats.
- Success: the task's own check (``env._check_success()``) at any control step, as
  :mod:`.evaluate` counts it. An episode stops :data:`SUCCESS_HOLD_S` after its success (the last
  target held, so a video shows it) or after ``max_seconds``.
- Videos: the policy's own camera images at each policy step (and the final state), all
  cameras side by side, at the policy's fps (:func:`anchordream.video.write_video`).

The execution is independent of the policy: :func:`run_episode` takes any *action source*
``source(obs, k) -> (8,)`` (``obs`` robosuite's observation dict at policy step ``k``);
:class:`LoadedPolicy` is the checkpoint's. The checkpoint is read from safetensors and JSON only
(LeRobot's ``from_pretrained``; a vision backbone's pretrained weights are not fetched: the
checkpoint holds them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError

from .record import OPEN_STEPS
from .scene import CONTROL_FREQ, make_env, observe, robot_state, seed_scene, task_spec

DEFAULT_FPS = 5
DEFAULT_MAX_SECONDS = 20.0
#: how long an episode goes on after its success, the last target held
SUCCESS_HOLD_S = 0.5
STATE = "observation.state"
IMAGES = "observation.images."
ACTION = "action"
STATE_DIM = 8
#: what lerobot-train writes into each checkpoint's pretrained_model/
REQUIRED_FILES = ("config.json", "policy_preprocessor.json", "policy_postprocessor.json")
WEIGHTS = ("model.safetensors", "model.safetensors.index.json")
RESULTS = "rollouts.json"

#: ``source(obs, k)``: the 8 absolute targets (7 joints, gripper opening) for policy step ``k``
ActionSource = Callable[[dict, int], np.ndarray]


@dataclass
class Episode:
    seed: int
    success: bool
    steps: int                    # control steps run (20 Hz), the opening of the gripper not counted
    seconds: float                # wall clock
    frames: np.ndarray | None = field(default=None, repr=False)   # (T, H, W * cameras, 3) uint8


@dataclass
class RolloutResult:
    task: str
    checkpoint: str
    seeds: list[int]
    successes: list[bool]
    steps: list[int]              # control steps per episode
    seconds: list[float]          # wall clock per episode
    videos: list[Path]
    fps: int
    gripper_threshold: float
    cameras: list[str]
    placement_range: float | None = None

    @property
    def success_rate(self) -> float:
        return sum(self.successes) / len(self.successes) if self.successes else 0.0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["videos"] = [str(v) for v in self.videos]
        d["success_rate"] = self.success_rate
        d["episodes"] = len(self.seeds)
        return d


# -- execution, whatever chooses the actions ---------------------------------------------------

def camera_observables(env, cameras: Sequence[str]) -> list[str]:
    return sorted(n for n in env.observation_names if n.startswith(tuple(f"{c}_" for c in cameras)))


def _draw(env, observables: Sequence[str], on: bool) -> None:
    """robosuite draws its camera observables at every control step; an episode draws them only
    at the policy's steps."""
    for name in observables:
        env.modify_observable(name, "enabled", on)


def _observe(env, drawn: Sequence[str]) -> dict:
    _draw(env, drawn, True)
    obs = observe(env)
    _draw(env, drawn, False)
    return obs


def _joints(env) -> np.ndarray:
    return env.sim.data.qpos[env.robots[0]._ref_joint_pos_indexes].copy()


def start_episode(env, seed: int, state: np.ndarray | None = None) -> None:
    """The scene of ``seed`` (:func:`seed_scene`), the gripper then opened over
    :data:`~.record.OPEN_STEPS` control steps with the joints held, as the recorder starts a demo
    (and the evaluator replays one); ``state``: a flattened MuJoCo state (a recorded demo's
    ``states[0]``) restored over it."""
    seed_scene(env, seed)
    env.reset()
    hold = _joints(env)
    for _ in range(OPEN_STEPS):
        env.step(np.r_[hold, -1.0])
    if state is not None:
        env.sim.set_state_from_flattened(np.asarray(state))
        env.sim.forward()


def frame(obs: dict, cameras: Sequence[str]) -> np.ndarray:
    """The cameras' images side by side (H, W * cameras, 3) uint8."""
    return np.concatenate([np.asarray(obs[f"{c}_image"], dtype=np.uint8) for c in cameras], axis=1)


def run_episode(env, seed: int, source: ActionSource, *, gripper_threshold: float, fps: int = DEFAULT_FPS,
                max_seconds: float = DEFAULT_MAX_SECONDS, cameras: Sequence[str] = (),
                keep_frames: bool = False, initial_state: np.ndarray | None = None) -> Episode:
    """One episode of ``env`` (a joint-controller env of :func:`.scene.make_env`, its ``cameras``
    drawn for the source and the video) from ``seed``'s scene (or ``initial_state`` restored over
    it: :func:`start_episode`), ``source`` choosing each policy step's targets (see the module's
    conventions)."""
    every = control_steps_per_action(fps)
    max_steps = int(round(max_seconds * CONTROL_FREQ))
    hold = int(round(SUCCESS_HOLD_S * CONTROL_FREQ))
    drawn = camera_observables(env, cameras)
    _draw(env, drawn, False)
    t0 = time.perf_counter()
    start_episode(env, seed, initial_state)
    target = _joints(env)
    start, goal, grip = target.copy(), target.copy(), -1.0
    frames: list[np.ndarray] = []
    success_at: int | None = None
    t = 0
    while t < max_steps and (success_at is None or t < success_at + hold):
        if t % every == 0:
            obs = _observe(env, drawn)
            if keep_frames and cameras:
                frames.append(frame(obs, cameras))
            if success_at is None:
                action = np.asarray(source(obs, t // every), dtype=np.float64).reshape(-1)
                if action.shape != (STATE_DIM,) or not np.isfinite(action).all():
                    raise AnchorDreamError(
                        f"the action source gave {action.shape[0]} values"
                        f"{'' if np.isfinite(action).all() else ' (not all finite)'} at step {t // every}; "
                        "the rollout executes 8: the next frame's 7 joint targets (rad) and gripper opening (m)")
                start, goal = target.copy(), action[:7]
                grip = 1.0 if action[7] < gripper_threshold else -1.0
        target = start + (goal - start) * ((t % every + 1) / every)
        env.step(np.r_[target, grip])
        t += 1
        if success_at is None and env._check_success():
            success_at = t
            start, goal = target.copy(), target.copy()   # hold the last target
    if keep_frames and cameras:
        frames.append(frame(_observe(env, drawn), cameras))
    return Episode(seed, success_at is not None, t, time.perf_counter() - t0,
                   np.stack(frames) if frames else None)


def control_steps_per_action(fps: int) -> int:
    if not (isinstance(fps, int | np.integer) and 0 < fps <= CONTROL_FREQ and CONTROL_FREQ % fps == 0):
        raise AnchorDreamError(f"policy fps {fps} must divide robosuite's {CONTROL_FREQ} Hz control rate: "
                               "use 1, 2, 4, 5, 10 or 20 (the training dataset's fps)")
    return CONTROL_FREQ // int(fps)


def make_rollout_env(task: str, cameras: Sequence[str], width: int, height: int,
                     placement_range: float | None = None):
    """The joint-controller env an episode runs in, its ``cameras`` drawn at ``width`` x ``height``;
    a camera the task does not have is an AnchorDreamError naming those it has."""
    try:
        return make_env(task, controller="joint", cameras=list(cameras), width=width, height=height,
                        placement_range=placement_range)
    except ValueError as exc:
        if "sensor for observable" not in str(exc):
            raise
    probe = make_env(task)
    have = list(probe.sim.model.camera_names)
    probe.close()
    missing = [c for c in cameras if c not in have]
    raise AnchorDreamError(f"robosuite's {task} has no camera {', '.join(missing)} (the policy's "
                           f"observation.images.<camera>); its cameras: {', '.join(have)}. Train on a "
                           f"dataset of {task}'s cameras")


def run_episodes(env, task: str, seeds: Sequence[int], source: ActionSource, *, gripper_threshold: float,
                 fps: int = DEFAULT_FPS, max_seconds: float = DEFAULT_MAX_SECONDS, cameras: Sequence[str] = (),
                 videos: int = 0, out: str | Path | None = None, reset: Callable[[int], None] | None = None,
                 log: Callable[[str], None] = print) -> tuple[list[Episode], list[Path]]:
    """:func:`run_episode` per seed (``reset(seed)`` before each); the first ``videos`` episodes'
    frames written to ``out/seed_<seed>.mp4``."""
    from anchordream.video import write_video

    if videos and out is None:
        raise AnchorDreamError("videos need an output folder: pass out (--out)")
    if videos and not cameras:
        raise AnchorDreamError("videos need cameras to draw")
    episodes, written = [], []
    for i, seed in enumerate(seeds):
        if reset is not None:
            reset(int(seed))
        ep = run_episode(env, int(seed), source, gripper_threshold=gripper_threshold, fps=fps,
                         max_seconds=max_seconds, cameras=cameras, keep_frames=i < videos)
        if ep.frames is not None:
            Path(out).mkdir(parents=True, exist_ok=True)
            written.append(write_video(Path(out) / f"seed_{seed}.mp4", ep.frames, fps))
            ep.frames = None
        episodes.append(ep)
        done = sum(e.success for e in episodes)
        log(f"{task} seed {seed}: {'success' if ep.success else 'failure'} ({ep.steps / CONTROL_FREQ:.1f} s sim, "
            f"{ep.seconds:.1f} s wall); {done}/{len(episodes)} so far")
    return episodes, written


# -- the checkpoint ----------------------------------------------------------------------------

def resolve_checkpoint(path: str | Path) -> Path:
    """The ``pretrained_model`` folder of what ``lerobot-train`` wrote: that folder, a checkpoint
    step (``checkpoints/<step>``, ``checkpoints/last``), ``checkpoints/`` or the run's output
    folder (its highest step); symbolic links resolved."""
    given = Path(path)
    if not given.exists():
        raise AnchorDreamError(f"checkpoint {given} not found; pass lerobot-train's output folder, its "
                               "checkpoints/<step> (or last), or a pretrained_model folder")
    p = given
    if not (p / "config.json").is_file():
        if (p / "pretrained_model").is_dir():
            p = p / "pretrained_model"
        else:
            root = p / "checkpoints" if (p / "checkpoints").is_dir() else p
            steps = sorted((d for d in root.iterdir() if d.name.isdigit() and (d / "pretrained_model").is_dir()),
                           key=lambda d: int(d.name))
            if steps:
                p = steps[-1] / "pretrained_model"
            elif (root / "last" / "pretrained_model").is_dir():
                p = root / "last" / "pretrained_model"
            else:
                raise AnchorDreamError(f"{given} holds no LeRobot checkpoint (no config.json with model.safetensors, "
                                       "no pretrained_model/, no checkpoints/<step>/pretrained_model/); pass the "
                                       "folder lerobot-train wrote")
    if (p / "adapter_config.json").is_file():
        raise AnchorDreamError(f"{p} is a PEFT adapter; merge it into its base policy and save that")
    missing = [f for f in REQUIRED_FILES if not (p / f).is_file()]
    if not any((p / w).is_file() for w in WEIGHTS):
        missing.append(WEIGHTS[0])
    if missing:
        raise AnchorDreamError(f"checkpoint {p} lacks {', '.join(missing)}; pass a pretrained_model folder as "
                               "lerobot-train writes it (policy weights, config and its pre/postprocessors)")
    return p.resolve()   # checkpoints/last names its step


def policy_inputs(config, where: str | Path = "the checkpoint") -> tuple[list[str], int, int]:
    """The cameras and the image size (W, H) a policy config takes, checked against the rollout's
    observation (state (8,) and robosuite camera images)."""
    inputs = dict(config.input_features or {})
    shapes = {k: tuple(v.shape) for k, v in inputs.items()}
    wanted = (f"{STATE} ({STATE_DIM},) and {IMAGES}<camera> (3, H, W) of the task's cameras (the datasets "
              "anchordream_robosuite.record and .replay write)")
    state = shapes.pop(STATE, None)
    cameras = [k[len(IMAGES):] for k in shapes if k.startswith(IMAGES)]
    others = [k for k in shapes if not k.startswith(IMAGES)]
    if state != (STATE_DIM,) or others or not cameras:
        got = ", ".join(f"{k} {s}" for k, s in {k: tuple(v.shape) for k, v in inputs.items()}.items()) or "nothing"
        raise AnchorDreamError(f"{where} takes {got}; the rollout feeds {wanted}: train on such a dataset")
    sizes = {shapes[IMAGES + c] for c in cameras}
    if len(sizes) != 1 or len(next(iter(sizes))) != 3 or next(iter(sizes))[0] != 3:
        raise AnchorDreamError(f"{where} takes images of shapes {sorted(sizes)}; the rollout draws every camera "
                               "at one size (3, H, W): train on a dataset whose cameras share one size")
    _, height, width = next(iter(sizes))
    action = tuple((config.output_features or {}).get(ACTION).shape) if ACTION in (config.output_features or {}) \
        else None
    if action != (STATE_DIM,):
        raise AnchorDreamError(f"{where} predicts {ACTION} of shape {action}; the rollout executes 8 absolute "
                               "targets (the next frame's 7 joints and gripper opening, the replay's lerobot/ "
                               "datasets): train on such actions, not record's OSC actions")
    return cameras, int(width), int(height)


def action_stats(*pipelines) -> dict[str, np.ndarray]:
    """The action's statistics (``min``, ``max``, ...) the (un)normalizer of a loaded processor
    pipeline holds (the training dataset's); {} when none does."""
    for pipeline in pipelines:
        for step in getattr(pipeline, "steps", ()):
            stats = getattr(step, "stats", None) or {}
            if isinstance(stats, dict) and ACTION in stats:
                return {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in stats[ACTION].items()}
    return {}


def default_gripper_threshold(stats: dict[str, np.ndarray], where: str | Path = "the checkpoint") -> float:
    """The middle of the action's gripper element (its 8th) between its min and max."""
    lo, hi = stats.get("min"), stats.get("max")
    if lo is None or hi is None or lo.size != STATE_DIM or hi.size != STATE_DIM:
        raise AnchorDreamError(f"{where} keeps no min and max of its 8-d action in its processors' stats; "
                               "pass the gripper threshold (metres of opening below which the gripper closes, "
                               "--gripper-threshold)")
    return float((lo[7] + hi[7]) / 2)


def _dataset_fps(folder: Path) -> int | None:
    """The fps of the dataset ``train_config.json`` names, when it is on this machine."""
    try:
        train = json.loads((folder / "train_config.json").read_text())
        root = (train.get("dataset") or {}).get("root")
        info = json.loads((Path(root) / "meta" / "info.json").read_text()) if root else None
    except (OSError, ValueError, AttributeError, TypeError):
        return None
    fps = (info or {}).get("fps")
    return int(fps) if isinstance(fps, int | float) and fps == int(fps) else None


class LoadedPolicy:
    """A checkpoint with its processors as an action source: ``policy(obs, k)`` -> (8,)."""

    def __init__(self, checkpoint: str | Path, task: str, *, device: str | None = None,
                 gripper_threshold: float | None = None, fps: int | None = None):
        import torch

        from lerobot.configs import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        self.path = resolve_checkpoint(checkpoint)
        self.task, self.text = task, task_spec(task).text
        try:
            config = PreTrainedConfig.from_pretrained(self.path)
        except (ValueError, FileNotFoundError, json.JSONDecodeError) as exc:
            raise AnchorDreamError(f"cannot read the policy config {self.path / 'config.json'}: "
                                   f"{str(exc).splitlines()[0]}") from None
        self.cameras, self.width, self.height = policy_inputs(config, self.path)
        if device is not None:
            if str(device).startswith("cuda") and not torch.cuda.is_available():
                raise AnchorDreamError(f"device {device} is not available here (torch sees no CUDA GPU); "
                                       "pass --device cpu or leave it out")
            config.device = str(device)
        if hasattr(config, "pretrained_backbone_weights"):
            config.pretrained_backbone_weights = None   # the checkpoint holds the backbone's weights
        self.device = str(config.device)
        self.policy = get_policy_class(config.type).from_pretrained(self.path, config=config)
        steps = json.loads((self.path / "policy_preprocessor.json").read_text()).get("steps", [])
        overrides = {"device_processor": {"device": self.device}} \
            if any(s.get("registry_name") == "device_processor" for s in steps) else None
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=self.path, preprocessor_overrides=overrides)
        if gripper_threshold is None:
            gripper_threshold = default_gripper_threshold(action_stats(self.postprocessor, self.preprocessor),
                                                          self.path)
        self.gripper_threshold = float(gripper_threshold)
        self.fps = int(fps) if fps is not None else (_dataset_fps(self.path) or DEFAULT_FPS)
        control_steps_per_action(self.fps)
        self._torch = torch

    def reset(self, seed: int) -> None:
        """A new episode: torch seeded with ``seed``, the policy's and processors' state cleared."""
        self._torch.manual_seed(seed)
        self.policy.reset()
        for pipeline in (self.preprocessor, self.postprocessor):
            if hasattr(pipeline, "reset"):
                pipeline.reset()

    def batch(self, obs: dict) -> dict:
        torch = self._torch
        joints, opening = robot_state(obs)
        batch = {STATE: torch.from_numpy(np.r_[joints, opening].astype(np.float32))[None], "task": self.text}
        for cam in self.cameras:
            image = np.asarray(obs[f"{cam}_image"])
            if image.shape != (self.height, self.width, 3):
                raise AnchorDreamError(f"camera {cam} drew {image.shape}, the policy takes "
                                       f"({self.height}, {self.width}, 3)")
            batch[IMAGES + cam] = torch.from_numpy(image).permute(2, 0, 1).float().div(255.0)[None].contiguous()
        return batch

    def __call__(self, obs: dict, k: int) -> np.ndarray:
        from lerobot.processor import policy_output_to_transition, transition_to_policy_action

        batch = self.preprocessor(self.batch(obs))
        with self._torch.inference_mode():
            action = transition_to_policy_action(policy_output_to_transition(self.policy.select_action(batch)))
        action = self.postprocessor(action)
        action = np.asarray(action.detach().to("cpu", self._torch.float64).numpy()).reshape(-1)
        if action.shape != (STATE_DIM,):
            raise AnchorDreamError(f"the policy gave a {action.shape[0]}-d action; the rollout executes 8 "
                                   "(7 joint targets and the gripper opening): train on such actions")
        return action


def rollout(checkpoint: str | Path, task: str, seeds: Sequence[int], *, placement_range: float | None = None,
            max_seconds: float = DEFAULT_MAX_SECONDS, fps: int | None = None,
            gripper_threshold: float | None = None, videos: int = 0, out: str | Path | None = None,
            device: str | None = None, log: Callable[[str], None] = print) -> RolloutResult:
    """Roll the checkpoint out in ``task`` once per seed (see the module's conventions); the first
    ``videos`` episodes written as ``out/seed_<seed>.mp4``. ``fps`` None: the training dataset's,
    else 5; ``gripper_threshold`` None: the middle of the action's gripper range in the
    checkpoint's stats; ``device`` None: the checkpoint's (the CPU when it is not here)."""
    task_spec(task)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise AnchorDreamError("no episode seeds given; pass held-out seeds (e.g. 10000, 10001, ...)")
    if max_seconds <= 0:
        raise AnchorDreamError(f"max_seconds {max_seconds} must be positive")
    if videos < 0:
        raise AnchorDreamError(f"videos {videos} must be 0 or more")
    if fps is not None:
        control_steps_per_action(fps)
    policy = LoadedPolicy(checkpoint, task, device=device, gripper_threshold=gripper_threshold, fps=fps)
    log(f"{policy.path}: {type(policy.policy).__name__} on {policy.device}, cameras {', '.join(policy.cameras)} at "
        f"{policy.width}x{policy.height}, {policy.fps} fps, gripper closes below {policy.gripper_threshold:.4f} m")
    env = make_rollout_env(task, policy.cameras, policy.width, policy.height, placement_range)
    try:
        episodes, written = run_episodes(env, task, seeds, policy, gripper_threshold=policy.gripper_threshold,
                                         fps=policy.fps, max_seconds=max_seconds, cameras=policy.cameras,
                                         videos=videos, out=out, reset=policy.reset, log=log)
    finally:
        env.close()
    return RolloutResult(task=task, checkpoint=str(policy.path), seeds=seeds,
                         successes=[e.success for e in episodes], steps=[e.steps for e in episodes],
                         seconds=[round(e.seconds, 3) for e in episodes], videos=written, fps=policy.fps,
                         gripper_threshold=policy.gripper_threshold, cameras=list(policy.cameras),
                         placement_range=placement_range)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m anchordream_robosuite.policy",
                                     description="Roll out a LeRobot policy checkpoint in a robosuite task.")
    parser.add_argument("checkpoint", help="lerobot-train's output folder, a checkpoints/<step> or a pretrained_model")
    parser.add_argument("--task", default="Lift", help="Lift, Stack or PickPlaceCan")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed-start", type=int, default=10000, help="first episode seed (held out from training)")
    parser.add_argument("--placement-range", type=float, default=None,
                        help="place the objects within +-this many metres of the table centre (as recorded)")
    parser.add_argument("--videos", type=int, default=3, help="write the first N episodes as MP4")
    parser.add_argument("--out", required=True, help="output folder: rollouts.json and the videos")
    parser.add_argument("--max-seconds", type=float, default=DEFAULT_MAX_SECONDS)
    parser.add_argument("--fps", type=int, default=None, help="policy rate (default: the training dataset's, else 5)")
    parser.add_argument("--gripper-threshold", type=float, default=None,
                        help="close below this target opening in metres (default: middle of the action's range)")
    parser.add_argument("--device", default=None, help="torch device (default: the checkpoint's, if available)")
    args = parser.parse_args(argv)
    try:
        if args.episodes < 1:
            raise AnchorDreamError(f"--episodes {args.episodes} must be at least 1")
        result = rollout(args.checkpoint, args.task, range(args.seed_start, args.seed_start + args.episodes),
                         placement_range=args.placement_range, max_seconds=args.max_seconds, fps=args.fps,
                         gripper_threshold=args.gripper_threshold, videos=args.videos, out=args.out,
                         device=args.device)
        from anchordream import atomic

        Path(args.out).mkdir(parents=True, exist_ok=True)
        atomic.write_json(Path(args.out) / RESULTS, result.to_dict())
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{result.task}: success rate {result.success_rate:.0%} ({sum(result.successes)}/{len(result.seeds)}, "
          f"seeds {result.seeds[0]}..{result.seeds[-1]}) -> {Path(args.out) / RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
