name: tasks
description: scripted solutions of the six tasks on MuJoCo, PyBullet and SAPIEN
tasks:
- task: DoubleBin-v0
  task_options:
    object: cube5
    goal_mode: se2
  label: DoubleBin-cube-se2
- task: DoubleBin-v0
  task_options:
    object: cube5
    goal_mode: se3
  label: DoubleBin-cube-se3
- task: DoubleBin-v0
  task_options:
    object: train
  label: DoubleBin-train-se2
- task: DoubleBin-v0
  task_options:
    object: unseen_instance
  label: DoubleBin-unseen_instance-se2
- task: DoubleBin-v0
  task_options:
    object: unseen_category
  label: DoubleBin-unseen_category-se2
- task: LiftCube-v0
  task_options: {}
  label: ''
- task: StackCube-v0
  task_options: {}
  label: ''
- task: PegInsertion-v0
  task_options: {}
  label: ''
- task: PickPlace-v0
  task_options: {}
  label: ''
- task: Door-v0
  task_options: {}
  label: ''
observation:
  camera_size: 128
  n_object_points: 400
  n_background_points: 1000
  goal_flow: ground_truth
  hand: points
backends:
- mujoco
- pybullet
- sapien
policies:
- scripted
episodes: 20
seed: 0
train:
  backend: mujoco
  steps: 2000
  random_steps: 500
  updates_per_step: 1.0
  buffer_size: 100000
  eval_every: 500
  eval_episodes: 10
  checkpoint_every: 500
  seeds:
  - 0
  device: auto
  torch_threads: 1
  workers: 1
  envs: 1
  eval_seed: 0
  truncation: bootstrap
  demos:
    episodes: 0
    ratio: 0.5
    seed: 0
    pretrain: 0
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
  episode_lengths: []
  object_splits: []
  checkpoints: {}
  eval_workers: 1
