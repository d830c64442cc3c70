name: transfer-lift
description: HACMan++ randomised on each engine, scored on MuJoCo, PyBullet and SAPIEN
  (LiftCube)
task: LiftCube-v0
task_options: {}
tasks: []
observation:
  camera_size: 128
  n_object_points: 64
  n_background_points: 192
  goal_flow: ground_truth
  hand: hidden
backends:
- mujoco
- pybullet
- sapien
policies:
- hacman_pp
- scripted
- random
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 14000
  random_steps: 1000
  updates_per_step: 0.5
  buffer_size: 100000
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds:
  - 0
  - 1
  device: auto
  torch_threads: 1
  workers: 2
  eval_seed: 1000000
  truncation: bootstrap
agent_options:
  hacman_pp:
    lr: 0.0003
    batch_size: 32
randomize:
  object_friction: []
  table_friction: []
  finger_friction: []
  object_mass: []
  object_scale: []
  gripper_gains: []
  timestep: []
  camera_position: 0.0
  camera_rotation: 0.0
  depth_noise: 0.0
  depth_dropout: 0.0
  seg_edge_error: 0.0
  seg_edge_width: 2
  evaluate: false
executor: local
transfer:
  train_backends:
  - mujoco
  - pybullet
  - sapien
  variants:
    randomized:
      object_friction:
      - 0.6
      - 1.2
      table_friction:
      - 0.5
      - 1.0
      finger_friction:
      - 1.0
      - 2.0
      object_mass:
      - 0.7
      - 1.4
      object_scale: []
      gripper_gains:
      - 0.8
      - 1.2
      timestep:
      - 0.0035
      - 0.0045
      camera_position: 0.005
      camera_rotation: 1.0
      depth_noise: 0.001
      depth_dropout: 0.02
      seg_edge_error: 0.1
      seg_edge_width: 2
      evaluate: false
  episode_lengths: []
  object_splits: []
  checkpoints: {}
  eval_workers: 2
