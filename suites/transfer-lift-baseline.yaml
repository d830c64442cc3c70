# Transfer, part 2 (does randomisation shrink the gap, and do the engines rank the agents
# alike): HACMan++ and the best LiftCube baseline of learning-lift (HACMan-logit), plain and
# randomised, trained on MuJoCo (2 seeds), scored on all three engines. The recipe is
# learning-lift's and transfer-lift's (the pipeline's fingerprints would accept their trials
# through transfer.checkpoints), but those ran on the physics before the controller and contact changes, so all
# eight trials train anew: 125 min on the 2-core VM (four pairs of 22-37 min, then ~2 min of
# scoring), 2026-12-16, results/transfer-lift-baseline.
# Run with `sgmp-bench transfer suites/transfer-lift-baseline.yaml`.
name: transfer-lift-baseline
description: HACMan++ and HACMan-logit, plain vs randomised on MuJoCo, scored on three engines (LiftCube)
task: LiftCube-v0
# the hand hidden: the committed LiftCube checkpoints and results were made without its points
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: hidden}
backends: [mujoco, pybullet, sapien]
policies: [hacman_pp, hacman_logit, scripted, random]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32}
  hacman_logit: {lr: 0.0003, batch_size: 32}
episodes: 50
seed: 0
train:
  steps: 14000
  random_steps: 1000
  updates_per_step: 0.5
  eval_every: 1000
  eval_episodes: 20
  checkpoint_every: 1000
  seeds: [0, 1]
  torch_threads: 1
  workers: 2
transfer:
  train_backends: [mujoco]
  eval_workers: 2
  variants:
    plain: {}
    randomized:
      object_friction: [0.6, 1.2]
      table_friction: [0.5, 1.0]
      finger_friction: [1.0, 2.0]
      object_mass: [0.7, 1.4]
      gripper_gains: [0.8, 1.2]
      timestep: [0.0035, 0.0045]
      camera_position: 0.005
      camera_rotation: 1.0
      depth_noise: 0.001
      depth_dropout: 0.02
      seg_edge_error: 0.1
