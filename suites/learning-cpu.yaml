# The CPU learning benchmark (not part of CI): the four agents, 3 seeds each, trained on MuJoCo
# DoubleBin (cube, se2 goals) and scored there. Budget: 12 trials x 3000 steps at the measured
# ~0.3 s per training step (two trials at a time, one core each) is about 2 hours here. NOT
# YET RUN: at this budget no agent is expected to learn the task; see README "Agents".
name: learning-cpu
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on DoubleBin (cube, se2), 3 seeds, CPU budget
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 10}
observation: {camera_size: 128, n_object_points: 100, n_background_points: 300}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 3000
  random_steps: 300
  updates_per_step: 1.0
  eval_every: 500
  eval_episodes: 20
  checkpoint_every: 500
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
