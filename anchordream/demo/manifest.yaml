# The demo task: `anchordream demo` writes the seed dataset and the tiny model next to a
# copy of this file, then runs every stage. Copy it as a starting point for your own task.
version: 1
name: piper-pick-place-demo
task: pick up the cube and place it on the target
seed:
  reader: lerobot
  path: seed
embodiment:
  name: piper
cameras:
  - name: front
    width: 96
    height: 64
    fovy: 55
    position: [0.85, 0.45, 0.55]
    look_at: [0.25, 0.0, 0.15]
  - name: wrist
    width: 96
    height: 64
    fovy: 75
    attach_to: link6
    pose: [[0.0, -0.77193, 0.635707, -0.07],
           [1.0, 0.0, 0.0, 0.0],
           [0.0, 0.635707, 0.77193, 0.04],
           [0.0, 0.0, 0.0, 1.0]]
expand:
  per_seed: 2
  seed: 0
  operators:
    - name: segment
    - name: perturb_keystates
      params: {range: 0.05, yaw: 0.2}
    - name: stitch
    - name: ik
    - name: retime
    - name: feasibility
render:
  renderer: mujoco
backbone:
  name: cosmos
  model: model            # a tiny random model on the CPU: the pipeline runs, the pictures are noise
  params: {device: cpu, safety_checker: none}
  generation: {steps: 2, guidance: 1.0, window: 33, condition_frames: 1, seed: 0}
output:
  path: output
execution:
  executor: process
