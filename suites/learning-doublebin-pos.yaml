# suites/learning-doublebin.yaml with one change for all four agents: `pos_feature: true`, each
# point's normalised position as three more backbone input features (the authors' option
# pos_in_feature, off in their configurations). Without it the points of a flat bin floor get
# nearly the same features wherever they are (tests/test_agents.py), so a critic map cannot
# tell where on the floor a move_to would put the object. The same budget and recipe as
# learning-doublebin. Its full run was lost before it was collected; HACMan++ alone,
# seeds 0 and 1: results/learning-doublebin/probe-pos (0.02, as without positions).
name: learning-doublebin-pos
description: suites/learning-doublebin.yaml with each point's position as a backbone input feature (pos_feature) for all four agents
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, pos_feature: true}
  pdqn: {lr: 0.0003, batch_size: 32, pos_feature: true}
  raps: {lr: 0.0003, batch_size: 32, pos_feature: true}
  hacman_logit: {lr: 0.0003, batch_size: 32, pos_feature: true}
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
