# An SO-101 task at the paper's settings, for a machine with a GPU and the released weights.
#
#   seed/    your ~50 demos as recorded by LeRobot (lerobot-record, robot.type=so101_follower):
#            a local LeRobot v3 dataset; the reader takes its units (degrees, gripper 0..100),
#            feature names and action kind from the so101 embodiment's `recording:`
#   models/cosmos-predict2-2b-video2world/   a local diffusers-format Cosmos-Predict2 folder
#   lora/so101-pick-place/                    the adapter fine-tuned on your demos
#
# `anchordream validate examples/so101/manifest.yaml` checks it once those folders exist;
# `python examples/so101/run.py` runs a CPU-sized version (scripted demos, expand, render).
version: 1
name: so101-pick-place
task: pick up the cube and place it on the target
seed:
  reader: lerobot
  path: seed
  params:
    cameras: {front: observation.images.front, wrist: observation.images.wrist}
embodiment:
  name: so101
cameras:                                 # SO-101's defaults; give calibrated ones for your rig
  - front
  - wrist
expand:
  per_seed: 10
  seed: 0
  operators:
    - name: segment
    - name: perturb_keystates
      params: {range: 0.05}              # the paper: +/-10 cm; the SO-101 reaches 14-30 cm out
    - name: recombine
      params: {choose: nearest}
    - name: stitch
    - name: ik                           # the SO-101's default weights: see its embodiment.yaml
    - name: feasibility
render:
  renderer: mujoco
backbone:
  name: cosmos
  model: models/cosmos-predict2-2b-video2world
  lora: [lora/so101-pick-place]
  params: {dtype: bfloat16, merge_lora: true}
  generation: {steps: 35, guidance: 7.0, window: 189, condition_frames: 1, seed: 0}
output:
  path: output
  writer: lerobot
  params: {repo_id: local/so101-pick-place-synthetic, robot_type: so101_follower}
execution:
  executor: process
