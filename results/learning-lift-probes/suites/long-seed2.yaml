name: probe-lift-long-lr3e4
description: HACMan++ LiftCube seed 2 (the unsettled seed of learning-lift), 12000 steps, lr 0.0003
task: LiftCube-v0
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 12000
  random_steps: 1000
  updates_per_step: 1.0
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [2]
  torch_threads: 1
  workers: 1
