# DoubleBin learned from the scripted oracle's demonstrations: HACMan++ and the three baselines,
# 3 seeds each, trained on MuJoCo DoubleBin-v0 (5 cm cube, se2 goals) and scored there on 50
# episodes per seed whose seeds no trial trained on (sgmp_bench/seeds.py).
# The recipe beyond the paper, from the probes in results/learning-doublebin-demos/NOTES.md:
# 1000 oracle episodes on demonstration seeds, in a buffer of their own that makes half of
# every batch (RLPD), 6000 updates on them alone before the first step, behaviour cloning on
# the actor (weight 10) and DQfD's large margin on the critic (0.2, weight 1) at their rows,
# and for HACMan++ the cross-entropy of its critic-map policy toward the demonstrated choice
# (choice_weight; the baselines have no such policy); the hand's points in the cloud flagged
# as a third class (hand_feature), positions as point features (pos_feature) and the goal
# features (each point's offset to the goal centroid and to the hand, the goal's relative yaw
# and the hand yaw that reaches it: goal_features). Then 2000 environment steps of RL with
# the demonstrations still half of every batch. Otherwise the recipe of
# suites/learning-doublebin.yaml (the `cpu` net, 64 + 192 points, batch 32, lr 3e-4, half an
# update per step, DoubleBin's task defaults).
# Controls: suites/learning-doublebin-bc.yaml (the demonstrations alone, no environment step)
# and suites/learning-doublebin.yaml (the paper's pure RL).
name: learning-doublebin-demos
description: HACMan++ vs P-DQN, RAPS and HACMan-logit on DoubleBin (cube, se2; MuJoCo) with oracle demonstrations, 3 seeds
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: points}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
agent_options:
  hacman_pp:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0, choice_weight: 1.0}
  pdqn: &recipe
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0}
  raps: *recipe
  hacman_logit: *recipe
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
  demos: {episodes: 1000, ratio: 0.5, pretrain: 6000}
