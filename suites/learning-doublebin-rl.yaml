# The no-demonstration control of suites/learning-doublebin-demos.yaml: HACMan++ with the same
# observation (hand points flagged, positions and goal features), network and budget (2000
# environment steps, half an update per step), learning from its own steps alone: what the
# demonstrations add. 3 seeds, 50 held-out episodes each, MuJoCo DoubleBin-v0 (5 cm cube, se2
# goals). The paper's protocol at a larger budget is suites/learning-doublebin.yaml.
name: learning-doublebin-rl
description: HACMan++ without demonstrations on DoubleBin (cube, se2; MuJoCo), the demonstration suite's budget, 3 seeds
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: points}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 2000
  random_steps: 0
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
