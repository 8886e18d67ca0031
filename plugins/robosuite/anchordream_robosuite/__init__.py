"""robosuite tasks for AnchorDream: scripted seed recording, camera import, task success.

- :mod:`.record`: scripted Lift / Stack / PickPlaceCan demos as robomimic HDF5 and LeRobot v3
  datasets, with the scene's cameras as calibration files (``python -m
  anchordream_robosuite.record``);
- :mod:`.cameras`: a robosuite camera as a :class:`~anchordream.camera.CameraSpec` in the
  robot base frame;
- :mod:`.evaluate`: replays expanded trajectories in their task, objects placed at their
  perturbed key states, under joint position control, and reports task success.

The plugin registers no component (it adds no renderer, reader or operator: the robomimic
and lerobot readers read what it records); its entry point lists it in ``anchordream
plugins``. robosuite is imported lazily, never by this module.
"""
