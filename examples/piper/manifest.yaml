# A PiPER task at the paper's settings, for a machine with a GPU and the released weights.
#
#   seed/    your ~50 teleoperated demos as a local LeRobot v3 dataset
#   models/cosmos-predict2-2b-video2world/   a local diffusers-format Cosmos-Predict2 folder
#   lora/piper-pick-place/                    the adapter fine-tuned on your demos
#
# `anchordream validate examples/piper/manifest.yaml` checks it once those folders exist;
# `anchordream demo` runs a CPU-sized version of the same task on bundled data.
version: 1
name: piper-pick-place
task: pick up the cube and place it on the target
seed:
  reader: lerobot
  path: seed
  params:
    joints: "observation.state[0:6]"     # radians
    gripper: "observation.state[6]"      # opening
    gripper_scale: 1.0                   # dataset units -> metres
    actions: action
    cameras: {front: observation.images.front, wrist: observation.images.wrist}
embodiment:
  name: piper
cameras:                                 # PiPER's defaults; give calibrated ones for your rig
  - front
  - wrist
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
    - name: retime
    - name: feasibility
render:
  renderer: mujoco
backbone:
  name: cosmos
  model: models/cosmos-predict2-2b-video2world
  lora: [lora/piper-pick-place]
  params: {dtype: bfloat16, merge_lora: true}
  generation: {steps: 35, guidance: 7.0, window: 189, condition_frames: 1, seed: 0}
output:
  path: output
  writer: lerobot
  params: {repo_id: local/piper-pick-place-synthetic, robot_type: piper}
execution:
  executor: process
