# The CPU learning benchmark (not part of CI): HACMan++ and the three baselines, 3 seeds each,
# trained on MuJoCo StackCube-v0 (ManiSkill2's task: grasp the red cube, put it on the green one,
# let go) and scored there. Budget: 12 trials x 10000 environment steps, one update per step,
# two trials at a time (one core each): about 80 minutes on the 2-core CPU machine.
# Chosen for the CPU (the paper's values in brackets): the `cpu` network with 64 + 192 points
# [400 + 1000, `paper` net], batch 32 [64], lr 3e-4 [1e-4], 500 random steps [10k], 5 primitives
# per episode, action_l2 1.0 (HER's penalty on the actions' magnitude; without it every actor
# saturated its parameters at +-1 within 1000 steps). The same options for all four agents.
# NOT YET RUN as a whole: single-seed HACMan++ probes with these options reached no held-out
# success within 10k steps (results/learning-probes), so this budget is not expected to separate
# the agents; see README "Agents".
name: learning-cpu
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on StackCube (MuJoCo), 3 seeds, CPU budget
task: StackCube-v0
task_options: {episode_length: 5}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, action_l2: 1.0}
  pdqn: {lr: 0.0003, batch_size: 32, action_l2: 1.0}
  raps: {lr: 0.0003, batch_size: 32, action_l2: 1.0}
  hacman_logit: {lr: 0.0003, batch_size: 32, action_l2: 1.0}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 10000
  random_steps: 500
  updates_per_step: 1.0
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
