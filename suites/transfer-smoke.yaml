# Seconds: the transfer pipeline end to end (the CLI test): a few training steps of HACMan++ on
# MuJoCo with and without randomisation, scored with the oracle and random on MuJoCo and PyBullet.
name: transfer-smoke
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 3}
observation: {camera_size: 64, n_object_points: 32, n_background_points: 64}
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
