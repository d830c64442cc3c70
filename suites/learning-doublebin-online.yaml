# One online arm of results/learning-doublebin-rl-probes/: HACMan++ from the committed BC
# network of seed 0 (train.init, a path from the project root: no pretraining here), 5000 online
# steps with the demonstrations half of every batch, scored on 100 held-out episodes that
# pair episode by episode with the BC network's own (bc-init/episodes.jsonl there). The options
# of the committed recipe; an arm of the probes adds its own, e.g.
#   --set agent_options.hacman_pp.freeze_norm_online=true --set agent_options.hacman_pp.n_step=10
# (docs/agents.md lists the online-phase options). About 12 minutes on one core of the 2-core VM.
name: learning-doublebin-online
description: HACMan++ seed 0, 5000 online steps on DoubleBin from the committed BC network
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: points}
backends: [mujoco]
policies: [hacman_pp]
agent_options:
  hacman_pp:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0, choice_weight: 1.0}
episodes: 100
seed: 0
train:
  backend: mujoco
  steps: 5000
  random_steps: 0
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0]
  torch_threads: 1
  workers: 1
  demos: {episodes: 1000, ratio: 0.5, pretrain: 6000}
  init: {hacman_pp: results/learning-doublebin-rl-probes/bc-init/train/hacman_pp/mujoco/suite/seed0}
