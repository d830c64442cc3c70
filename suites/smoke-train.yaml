# Seconds: every learning agent trains a few steps on MuJoCo and is scored on it (the CLI test).
name: smoke-train
description: tiny training run of the four agents (seconds; a wiring check, not a result)
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 3}
observation: {camera_size: 64, n_object_points: 32, n_background_points: 64}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
episodes: 2
seed: 0
train:
  backend: mujoco
  steps: 24
  random_steps: 8
  eval_every: 12
  eval_episodes: 2
  checkpoint_every: 12
  seeds: [0]
  workers: 2
agent_options:
  hacman_pp: {batch_size: 8}
  pdqn: {batch_size: 8}
  raps: {batch_size: 8}
  hacman_logit: {batch_size: 8}
