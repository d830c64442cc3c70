# Issue 11's DoubleBin learning result: HACMan++ and the three baselines, 3 seeds each, trained
# on MuJoCo DoubleBin-v0 (5 cm cube, se2 goals, 10 primitives per episode) and scored there on
# 50 held-out episodes per seed. Two trials at a time, one torch thread each. Options as
# suites/learning-lift.yaml (the `cpu` net, 64 + 192 points, batch 32, lr 3e-4, 1000 random
# steps, 7000 steps per trial) with DoubleBin's task defaults (the authors' values: temperature
# 0.1, TD target clamped to [-20, 0]); the same for every agent.
# Run 2026-12-16 and stopped after HACMan++ seeds 0 and 1: 0.00 and 0.05 held-out success at
# 7000 steps (26 min per trial), return rising; results/learning-doublebin/NOTES.md.
name: learning-doublebin
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on DoubleBin (cube, se2; MuJoCo), 3 seeds, CPU budget
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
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
