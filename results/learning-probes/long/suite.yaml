name: long
description: ''
task: StackCube-v0
task_options:
  episode_length: 5
tasks: []
observation:
  camera_size: 128
  n_object_points: 64
  n_background_points: 192
  goal_flow: ground_truth
  hand: hidden
backends:
- mujoco
policies:
- hacman_pp
- pdqn
episodes: 20
seed: 0
train:
  backend: mujoco
  steps: 25000
  random_steps: 500
  updates_per_step: 1.0
  buffer_size: 100000
  eval_every: 2500
  eval_episodes: 20
  checkpoint_every: 2500
  seeds:
  - 0
  device: auto
  torch_threads: 1
  workers: 2
  eval_seed: 1000000
  truncation: bootstrap
agent_options:
  hacman_pp:
    lr: 0.0003
    batch_size: 32
    action_l2: 1.0
  pdqn:
    lr: 0.0003
    batch_size: 32
    action_l2: 1.0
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
  episode_lengths: []
  object_splits: []
  checkpoints: {}
  eval_workers: 1
