# learning-lift with the `small` net (policies/networks.py: `cpu` at half the widths and half the
# first level's centroids; one update about a third of `cpu`'s): does the cheaper update learn
# LiftCube as well (issue 11: updates 3x cheaper, HACMan++ >= 0.8)? Everything else as in
# suites/learning-lift.yaml.
name: learning-lift-small
description: learning-lift with the small net (HACMan++ vs P-DQN, RAPS and HACMan-logit on LiftCube, MuJoCo, 3 seeds)
task: LiftCube-v0
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192}
backends: [mujoco]
policies: [hacman_pp, pdqn, raps, hacman_logit]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32, net: small}
  pdqn: {lr: 0.0003, batch_size: 32, net: small}
  raps: {lr: 0.0003, batch_size: 32, net: small}
  hacman_logit: {lr: 0.0003, batch_size: 32, net: small}
episodes: 50
seed: 0
train:
  backend: mujoco
  steps: 14000
  random_steps: 1000
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
