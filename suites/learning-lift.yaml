# Issue 11's LiftCube learning result: HACMan++ and the three baselines, 3 seeds each, trained on
# MuJoCo LiftCube-v0 and scored there on 50 held-out episodes per seed. Two trials at a time, one
# torch thread each. Options: the `cpu` net with 64 + 192 points [paper: 400 + 1000, `paper`
# net], batch 32 [64], lr 3e-4 [1e-4], 1000 random steps [10k], 7000 steps per trial; LiftCube's
# task defaults (temperature 1.5, TD target clamped to [-6.75, 0]); the same for every agent.
# Budget on the 2-core VM, from the measured step costs (HACMan++ ~0.18 s per step at batch 32
# with two trials running, the baselines less, HACMan-logit more): about 130 minutes.
# Run 2026-12-16 (finished on --resume): HACMan++ 0.78 / 0.84 / 0.44 on 50 held-out episodes per
# seed (mean 0.69, target 0.8), HACMan-logit 0.71, RAPS 0.53, P-DQN 0.47;
# results/learning-lift/NOTES.md.
name: learning-lift
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on LiftCube (MuJoCo), 3 seeds, CPU budget
task: LiftCube-v0
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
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
  steps: 7000
  random_steps: 1000
  updates_per_step: 1.0
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
