# Seconds: the transfer pipeline end to end (the CLI test): a few training steps of HACMan++ on
# MuJoCo with and without randomisation, scored with the oracle and random on MuJoCo and PyBullet.
name: transfer-smoke
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 3}
# 160 background points: at 64 the floor is sampled so sparsely (one point per ~50 cm^2) that
# the oracle's one move_to sometimes cannot reach its target from any of them (5 of 40 episodes here)
observation: {camera_size: 64, n_object_points: 32, n_background_points: 160}
backends: [mujoco, pybullet]
policies: [hacman_pp, scripted, random]
episodes: 2
seed: 0
train:
  steps: 16
  random_steps: 8
  eval_every: 8
  eval_episodes: 1
  checkpoint_every: 8
  seeds: [0]
agent_options:
  hacman_pp: {batch_size: 8}
transfer:
  train_backends: [mujoco]
  variants:
    plain: {}
    dr: {object_friction: [0.6, 1.2], depth_noise: 0.001}
  episode_lengths: [1, 3]
