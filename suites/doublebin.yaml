# The default `make run` suite: the committed DoubleBin agents, trained on MuJoCo by
# suites/learning-doublebin-demos.yaml (results/learning-doublebin-demos/: HACMan++ and
# HACMan-logit, training seed 0 each), scored beside the scripted oracle and a random policy on
# DoubleBin (5 cm cube, se2 goals) on MuJoCo, PyBullet and SAPIEN, 30 episodes per cell on
# evaluation seeds no trial trained on. Nothing is trained: transfer.checkpoints names the
# finished training runs, and the run refuses them if this suite's task, observation, agent
# options or training block differ from the ones they were trained with (which is why those
# blocks repeat the training suite's). To train the agents yourself:
# python -m sgmp_bench run suites/learning-doublebin-demos.yaml (about two hours on 2 cores).
name: doublebin
description: DoubleBin (cube, se2) on MuJoCo, PyBullet and SAPIEN; committed HACMan++ and HACMan-logit agents, oracle, random
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2}
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: points}
backends: [mujoco, pybullet, sapien]
policies: [hacman_pp, hacman_logit, scripted, random]
agent_options:
  hacman_pp:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0, choice_weight: 1.0}
  hacman_logit:
    {lr: 0.0003, batch_size: 32, pos_feature: true, hand_feature: true, goal_features: true,
     bc_weight: 10.0, margin_weight: 1.0}
episodes: 30
seed: 0
train:
  backend: mujoco
  steps: 2000
  random_steps: 0
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0]
  torch_threads: 1
  workers: 2
  demos: {episodes: 1000, ratio: 0.5, pretrain: 6000}
transfer:
  checkpoints:
    hacman_pp/mujoco/suite/seed0: results/agents/doublebin-hacman_pp-seed0
    hacman_logit/mujoco/suite/seed0: results/agents/doublebin-hacman_logit-seed0
