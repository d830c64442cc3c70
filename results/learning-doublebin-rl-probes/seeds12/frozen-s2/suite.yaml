name: arm-frozen-s2
description: HACMan++ seed 2, 5000 online steps from the BC initialisation (frozen,
  lr 1e-12 online, so that only BatchNorm statistics move)
task: DoubleBin-v0
task_options:
  object: cube5
  goal_mode: se2
tasks: []
observation:
  camera_size: 128
  n_object_points: 64
  n_background_points: 192
  goal_flow: ground_truth
  hand: points
backends:
- mujoco
policies:
- hacman_pp
episodes: 100
seed: 0
train:
  backend: mujoco
  steps: 5000
  random_steps: 0
  updates_per_step: 0.5
  buffer_size: 100000
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds:
  - 2
  device: auto
  torch_threads: 1
  workers: 1
  envs: 1
  eval_seed: 0
  truncation: bootstrap
  demos:
    episodes: 1000
    ratio: 0.5
    seed: 0
    pretrain: 6000
  init:
    hacman_pp: results/learning-doublebin-rl-probes/bc-init-s12/train/hacman_pp/mujoco/suite/seed2
agent_options:
  hacman_pp:
    lr: 1.0e-12
    batch_size: 32
    pos_feature: true
    hand_feature: true
    goal_features: true
    bc_weight: 10.0
    margin_weight: 1.0
    choice_weight: 1.0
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
