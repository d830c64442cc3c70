# The paper's scale, for a GPU or a cluster: 2M environment steps, 400 + 1000 points, the `paper`
# PointNet++, 10k random steps first, the four agents with 3 seeds, trained on MuJoCo and scored
# on all three engines. Runs on the GPU when torch sees one (device: auto). One training update
# of the paper network at batch 64 takes ~24 s on one CPU core here: do not run this on a laptop.
# The replay buffer stores ~160 kB per transition at this size (points, features and the
# PointNet++ grouping indices): 100k transitions is ~16 GB of memory.
name: doublebin-paper
description: the paper's DoubleBin training scale (GPU or cluster)
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 10}
observation: {camera_size: 128, n_object_points: 400, n_background_points: 1000}
backends: [mujoco, pybullet, sapien]
policies: [hacman_pp, pdqn, raps, hacman_logit]
episodes: 100
seed: 0
train:
  backend: mujoco
  steps: 2000000
  random_steps: 10000
  updates_per_step: 1.0
  buffer_size: 100000
  eval_every: 20000
  eval_episodes: 50
  checkpoint_every: 20000
  seeds: [0, 1, 2]
  device: auto
  torch_threads: 2
agent_options:
  hacman_pp: {net: paper}
  pdqn: {net: paper}
  raps: {net: paper}
  hacman_logit: {net: paper}
