# The LiftCube learning result: HACMan++ and the three baselines, 3 seeds each, trained on
# MuJoCo LiftCube-v0 and scored there on 50 held-out episodes per seed. Two trials at a time, one
# torch thread each. Options: the `cpu` net with 64 + 192 points [paper: 400 + 1000, `paper`
# net], batch 32 [64], lr 3e-4 [1e-4], 1000 random steps [10k], 14000 steps per trial at half an
# update per step (6500 updates); LiftCube's task defaults (temperature 1.5, TD target clamped
# to [-6.75, 0]); the same for every agent.
# Why half an update per step: the update is ~3/4 of a step's cost here, and the supervised
# grasp-point probe showed the critic memorising the clouds it was fitted on; at one update per
# step and 7000 steps (the first run, results/learning-lift-7k) HACMan++ reached 0.69. Budget on
# the 2-core VM from the measured costs (env + acting ~36 ms per step, updates 71-165 ms with two
# trials running): about 130 minutes.
# Run 2026-12-16 in 130 min (7799 s): HACMan++ 0.90 / 0.96 / 0.86 on 50 held-out episodes per seed
# (mean 0.907; target 0.8), HACMan-logit 0.827, RAPS 0.727, P-DQN 0.707;
# results/learning-lift/NOTES.md.
name: learning-lift
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on LiftCube (MuJoCo), 3 seeds, CPU budget
task: LiftCube-v0
# the hand hidden: the committed LiftCube checkpoints and results were made without its points
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: hidden}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32}
  pdqn: {lr: 0.0003, batch_size: 32}
  raps: {lr: 0.0003, batch_size: 32}
  hacman_logit: {lr: 0.0003, batch_size: 32}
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
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
