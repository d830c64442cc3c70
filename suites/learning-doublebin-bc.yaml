# The behaviour-cloning control of suites/learning-doublebin-demos.yaml: HACMan++ with the same
# observation, options and demonstrations (1000 oracle episodes, 6000 updates on them alone),
# and no environment step: what the demonstrations teach without online RL. 3 seeds, 50
# held-out episodes each, MuJoCo DoubleBin-v0 (5 cm cube, se2 goals).
name: learning-doublebin-bc
description: HACMan++ behaviour cloning from 1000 oracle episodes on DoubleBin (cube, se2; MuJoCo), 3 seeds
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: points}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0, choice_weight: 1.0}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 0
  eval_episodes: 20
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
  demos: {episodes: 1000, ratio: 0.5, pretrain: 6000}
