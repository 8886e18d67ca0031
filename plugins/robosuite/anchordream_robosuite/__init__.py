"""robosuite tasks for AnchorDream: scripted seeds, camera import, task success, truth for new trajectories.

- :mod:`.record`: scripted Lift / Stack / PickPlaceCan demos as robomimic HDF5 and LeRobot v3
  datasets, with the scene's cameras as calibration files (``anchordream-robosuite-record``);
- :mod:`.cameras`: a robosuite camera as a :class:`~anchordream.camera.CameraSpec` in the
  robot base frame;
- :mod:`.evaluate`: replays expanded trajectories in their task, objects placed at their
  perturbed key states, under joint position control, and reports task success;
- :mod:`.replay`: the same replay with the task's cameras recorded frame for frame: the true
  video of a new trajectory and robosuite's segmentation beside it
  (``anchordream-robosuite-replay``);
- :mod:`.fidelity`: a generated video against that truth (object centroids, robot PSNR);
- :mod:`.demo`: the ``lift`` demo (``anchordream demo --task lift``): fresh Lift seeds and the
  model trained here from scratch (``models/lift``).

The plugin registers one component, the ``lift`` demo; the robomimic and lerobot readers read
what it records. robosuite is imported lazily, never by this module.
"""

from anchordream import hookimpl


@hookimpl
def anchordream_register_demos(register):
    register("lift", "anchordream_robosuite.demo:prepare",
             requires={"robosuite": "--no-deps robosuite==1.5.2", "anchordream_cosmos": "anchordream-cosmos"},
             description="fresh robosuite Lift seeds and the anchored model trained here from scratch")
