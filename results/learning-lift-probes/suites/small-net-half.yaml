# HACMan++ on LiftCube with the `small` net (cpu at half the widths), seeds 0 and 1, else
# learning-lift.yaml (results/learning-lift-probes/NOTES.md, "A cheaper network")
name: probe-lift-small
description: HACMan++ on LiftCube with the small net, seeds 0 and 1
task: LiftCube-v0
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, net: small}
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
