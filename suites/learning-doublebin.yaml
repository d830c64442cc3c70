# The paper's pure-RL DoubleBin protocol at a CPU budget: HACMan++ and the three baselines, 3 seeds each, trained
# on MuJoCo DoubleBin-v0 (5 cm cube, se2 goals, 10 primitives per episode) and scored there on
# 50 held-out episodes per seed. Two trials at a time, one torch thread each. The recipe of
# suites/learning-lift.yaml (the `cpu` net, 64 + 192 points, batch 32, lr 3e-4, 1000 random
# steps, half an update per step) with DoubleBin's task defaults (the authors' values:
# temperature 0.1, TD target clamped to [-20, 0]); the same for every agent.
# Budget: a DoubleBin step costs about what a LiftCube one does here (HACMan++ ~100 ms per step
# with two trials running, measured at the start of this run), so 12000 steps per trial (5500
# updates) and an evaluation every 2000 steps keep the twelve trials within 150 minutes.
# A first run (7000 steps, one update per step) was stopped after HACMan++ seeds 0 and 1:
# 0.00 and 0.05 held-out success (results/learning-doublebin/NOTES.md).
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
  steps: 12000
  random_steps: 1000
  updates_per_step: 0.5
  eval_every: 2000
  eval_episodes: 20
  checkpoint_every: 2000
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
