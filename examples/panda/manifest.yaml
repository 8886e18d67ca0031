# A Panda task from robomimic / RoboCasa demos, at the paper's settings, for a machine with a
# GPU and the released weights.
#
#   seed/demo.hdf5   your demos as robomimic records them (robosuite, OSC_POSE controller)
#   models/cosmos-predict2-2b-video2world/   a local diffusers-format Cosmos-Predict2 folder
#   lora/panda-pick-place/                    the adapter fine-tuned on your demos
#
# The synthetic LeRobot dataset keeps the demos' action space: OSC_POSE inputs recomputed
# from each trajectory's TCP motion with the same controller limits (robosuite's defaults).
# `anchordream validate examples/panda/manifest.yaml` checks it once those folders exist;
# `python examples/panda/run.py` runs a CPU-sized version (scripted demos, expand, render, write).
version: 1
name: panda-pick-place
task: pick up the cube and place it on the target
seed:
  reader: robomimic
  path: seed/demo.hdf5
  params:
    fps: 20                              # robomimic's control rate
    action_kind: osc_pose
    osc_position_max: 0.05               # the controller's output_max (robosuite's default OSC_POSE)
    osc_rotation_max: 0.5
    image_convention: opengl             # robosuite's images are stored upside down
embodiment:
  name: panda
cameras:                                 # the Panda's defaults; give calibrated ones for your rig
  - left
  - right
expand:
  per_seed: 10
  seed: 0
  operators:
    - name: segment
    - name: perturb_keystates
      params: {range: 0.10}              # the paper: up to +/-10 cm in the horizontal plane
    - name: recombine
      params: {choose: nearest}
    - name: stitch
    - name: ik
    - name: feasibility
render:
  renderer: mujoco
backbone:
  name: cosmos
  model: models/cosmos-predict2-2b-video2world
  lora: [lora/panda-pick-place]
  params: {dtype: bfloat16, merge_lora: true}
  generation: {steps: 35, guidance: 7.0, window: 189, condition_frames: 1, seed: 0}
output:
  path: output
  writer: lerobot
  params: {repo_id: local/panda-pick-place-synthetic}
execution:
  executor: process
