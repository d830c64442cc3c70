name: transfer
description: train on MuJoCo (plain / randomised), evaluate on MuJoCo, PyBullet and
  SAPIEN
task: DoubleBin-v0
task_options:
  object: cube5
  goal_mode: se2
  episode_length: 10
tasks: []
observation:
  camera_size: 128
  n_object_points: 100
  n_background_points: 300
  goal_flow: ground_truth
  hand: hidden
backends:
- mujoco
- pybullet
- sapien
policies:
- hacman_pp
- pdqn
- scripted
- random
episodes: 20
seed: 0
train:
  backend: mujoco
  steps: 1500
  random_steps: 300
  updates_per_step: 1.0
  buffer_size: 100000
  eval_every: 500
  eval_episodes: 10
  checkpoint_every: 500
  seeds:
  - 0
  - 1
  - 2
  device: auto
  torch_threads: 1
  workers: 2
  eval_seed: 1000000
agent_options: {}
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
  variants:
    plain:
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
  episode_lengths:
  - 10
  - 20
  - 30
  object_splits: []
  checkpoints: {}
  eval_workers: 2
