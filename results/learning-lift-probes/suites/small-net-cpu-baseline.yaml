# HACMan++ on LiftCube with the `cpu` net on the physics of 2026-12-21 (after the fidelity
# changes), seeds 0 and 1, else
# learning-lift.yaml: the baseline for small-net-half.yaml (NOTES.md, "A cheaper network")
name: probe-lift-cpu
description: HACMan++ on LiftCube with the cpu net, seeds 0 and 1 (todays physics)
task: LiftCube-v0
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, net: cpu}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 14000
  random_steps: 1000
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1]
  torch_threads: 1
  workers: 2
