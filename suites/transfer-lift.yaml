# Transfer, part 1 (the 3 x 3 matrix): HACMan++ trained with domain randomisation on each of
# MuJoCo, PyBullet and SAPIEN (2 seeds), each scored on all three engines, with the scripted
# oracle and random policy as references. LiftCube-v0 with learning-lift's recipe (the `cpu`
# net, 64 + 192 points, batch 32, lr 3e-4, 1000 random steps, 14000 steps at half an update per
# step). Run with `sgmp-bench transfer suites/transfer-lift.yaml`: 110 minutes on the 2-core VM
# (2026-12-16; results/transfer-lift).
name: transfer-lift
description: HACMan++ randomised on each engine, scored on MuJoCo, PyBullet and SAPIEN (LiftCube)
task: LiftCube-v0
# the hand hidden: the committed LiftCube checkpoints and results were made without its points
observation: {camera_size: 128, n_object_points: 64, n_background_points: 192, hand: hidden}
backends: [mujoco, pybullet, sapien]
policies: [hacman_pp, scripted, random]
agent_options:
  hacman_pp: {lr: 0.0003, batch_size: 32}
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
  train_backends: [mujoco, pybullet, sapien]
  eval_workers: 2
  variants:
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
