"""The plugin contract.

Every plugin is a module named by an entry point in the ``anchordream`` group. It defines
one or more of the hooks below, marked with :data:`anchordream.hookimpl`. Each hook is
called once, when the plugin manager is first asked for that kind of component, with a
``register`` callback::

    register(name, factory, *, params=None, requires=(), description="")

- ``name``: unique across all plugins of that kind (a duplicate is an error naming both
  distributions).
- ``factory``: the class or function that builds the component, or a ``"module:attr"``
  string imported only when the component is first built, so that listing plugins never
  imports torch, mujoco or pybullet.
- ``params``: a pydantic model of the component's parameters; ``anchordream validate``
  checks the manifest's parameters against it without building anything. When omitted, a
  ``Params`` attribute of the factory is used if the factory is a class.
- ``requires``: import names of the heavy dependencies (``["mujoco"]``); if one cannot be
  found the component is listed as unavailable, with the pip command to fix it.

A hook that raises registers none of its components; a hook whose name matches none below
(a misspelling) makes the whole plugin an error. Either way ``anchordream plugins`` lists
the plugin with the reason. Hook modules must stay light: no heavy import at module level.
"""

import pluggy

PROJECT = "anchordream"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def anchordream_register_embodiments(register):
    """Register robot embodiments.

    Called when an embodiment is first looked up. ``factory(**params)`` must return an
    object with joint names and limits, ``fk``, ``ik``, collision checks and the robot
    description a renderer loads (see ``anchordream.embodiment``).
    """


@hookspec
def anchordream_register_renderers(register):
    """Register robot-only renderers.

    Called when a renderer is first looked up. ``factory(embodiment, **params)`` must return
    an object that renders a joint trajectory from a list of cameras and returns per camera
    RGB (T, H, W, 3) uint8, the robot mask (T, H, W) bool and depth in metres.
    """


@hookspec
def anchordream_register_operators(register):
    """Register trajectory operators for the expansion stage.

    Called when an operator is first looked up. ``factory(**params)`` must return a callable
    ``op(trajectories, context) -> trajectories`` that is deterministic for the random
    generator in ``context`` and records its parameters in each trajectory's provenance.
    """


@hookspec
def anchordream_register_backbones(register):
    """Register video diffusion backbones.

    Called when a backbone is first looked up. ``factory(embodiment=None, **params)`` must
    return an :class:`anchordream.generation.Backbone`: it generates a video from a
    robot-only render, a prompt, a trajectory and generation settings. ``embodiment`` is the
    run's robot (its FK gives the trajectory features); a backbone that needs it and got
    none says so when given a trajectory. Its ``params`` model may define
    ``check_run(self, frame_shape, window, render=None) -> list[str]``: the problems the backbone will
    meet with tiled frames of ``frame_shape`` (height, width) in windows of ``window`` frames
    rendered with the renderer parameters ``render`` (the manifest's, or None where unknown),
    found from configuration files only (no weights, no heavy imports); ``anchordream
    validate`` and the pipeline report each as one line before any work
    (``anchordream.config.run_checks``). The factory may also offer a classmethod
    ``convert_checkpoint(src, out, *, base=None, lora_alpha=None) -> dict``: write another
    codebase's checkpoint ``src`` as an adapter folder ``out`` for this backbone (``base``: the
    model folder it was fine-tuned from), returning what it wrote;
    ``anchordream convert-checkpoint`` calls it.
    """


@hookspec
def anchordream_register_trainers(register):
    """Register trainers that fine-tune a backbone, under the backbone's name.

    Called when ``anchordream train`` first looks one up. ``factory(run, restart=False)``
    gets the run context (:class:`anchordream.stages.RunContext`: manifest, embodiment,
    cameras, layout, prompt rule; ``anchordream.stages.training_data.training_pairs(run)``
    gives the real video / render pairs) and must return an object with ``step`` (the step
    it starts from) and ``run()`` (train to ``train.steps``, checkpointing into
    ``train.output``; returns a log with ``loss`` and ``seconds_per_step``). Its ``params``
    model validates the manifest's ``train.params``.
    """


@hookspec
def anchordream_register_dataset_readers(register):
    """Register readers of seed demonstrations (LeRobot, robomimic HDF5, ...).

    Called when a reader is first looked up. ``factory(**params)`` must return an object
    whose ``read(path, episodes=None)`` returns the seed trajectories (only ``episodes``,
    indices from 0, when given), and optionally ``read_videos(path, episodes, cameras)``
    their real camera frames (training needs them).
    """


@hookspec
def anchordream_register_dataset_writers(register):
    """Register writers of synthetic datasets.

    Called when a writer is first looked up. ``factory(**params)`` must return an object
    whose ``write(path, episodes, fps, *, robot_type=None)`` writes generated episodes
    (videos, states, actions, task text) to ``path``, all or nothing. A ``write`` that also
    takes ``seeds`` is given the seed dataset's path (to copy the seeds in beside them).
    """


@hookspec
def anchordream_register_executors(register):
    """Register executors that run the pipeline's independent jobs (processes, Ray, ...).

    Called when an executor is first looked up. ``factory(**params)`` must return an object
    with ``map(fn, items, description)`` that returns results in the order of ``items``. It
    may also offer ``map_with_state(factory, fn, items, description, on_result=None)``: each
    worker builds ``factory()`` once (the generate stage's backbone) and runs ``fn(state,
    item)``; ``on_result(i, result)`` is called in the calling process as each item finishes.
    Without it the generate stage builds the backbone once in the calling process.

    To stream (``synthesize`` feeds each stage's results to the next as they come, and stage
    by stage without these), an executor offers ``stream(fn, items, description, total=None)``
    and ``stream_with_state(factory, fn, items, description, total=None)``: each returns an
    ``anchordream.executors.JobStream`` of ``(index, result)`` pairs in the order the jobs
    finish, reads ``items`` lazily (another stream's results), and stops its workers when
    closed. ``prepare(factory)`` may start the workers of a ``stream_with_state`` to come
    (the pipeline calls it before expanding, so models load meanwhile) and returns what ends
    those no stream took. ``anchordream.executors.ProcessExecutor`` and the ``ray`` plugin's
    executor are the ones to read.
    """


@hookspec
def anchordream_register_demos(register):
    """Register demo tasks that ``anchordream demo --task NAME`` runs end to end.

    Called when a demo is first looked up. ``factory(out, *, seeds, per_seed, console)``
    writes the demo's inputs into the folder ``out`` (its seed dataset, its model, its
    manifest; what is already there and up to date may be kept) and returns the manifest's
    path; the command then runs that manifest's pipeline, prints its summary and reads the
    written dataset back, the same for every demo. ``console`` is a rich console for progress.
    """


@hookspec
def anchordream_register_segmenters(register):
    """Register robot segmenters: what tells which generated demos to trust
    (:mod:`anchordream.consistency`).

    Called when a segmenter is first looked up (``consistency.name``). ``factory(**params)``
    must return an object with:

    - ``train(frames, folder, restart=False, progress=None) -> dict``: fit to the labelled
      frames ``frames()`` returns (a :class:`~anchordream.consistency.labels.LabelledFrames`:
      the seed demos' real views and their renders' robot masks; called only when there is
      training to do) and write the trained segmenter into the folder ``folder``, going on from
      what an earlier call left there unless ``restart``; its ``segmenter.json`` is written
      last and changes whenever the weights do. ``progress(step, loss)`` after each step.
      Returns at least ``started_at`` and ``step`` (the steps it resumed at and reached),
      ``loss`` (per step) and ``holdout_iou`` (on frames it did not train on, or None);
    - ``load(folder)``: the trained segmenter, an object whose ``masks(frames)`` takes
      (N, H, W, 3) uint8 frames of any size and returns (N, H, W) bool robot masks.
    """


#: kind name -> hook name; the order is the order ``anchordream plugins`` lists them in.
KINDS = {
    "embodiment": "anchordream_register_embodiments",
    "renderer": "anchordream_register_renderers",
    "operator": "anchordream_register_operators",
    "backbone": "anchordream_register_backbones",
    "trainer": "anchordream_register_trainers",
    "dataset_reader": "anchordream_register_dataset_readers",
    "dataset_writer": "anchordream_register_dataset_writers",
    "executor": "anchordream_register_executors",
    "demo": "anchordream_register_demos",
    "segmenter": "anchordream_register_segmenters",
}
