# The sim-to-sim transfer example (results/transfer): HACMan++ and P-DQN trained on MuJoCo with and
# without domain randomisation, 3 seeds each, then scored with the scripted oracle and the random
# policy on MuJoCo, PyBullet and SAPIEN with the same episode seeds. DoubleBin, 5 cm cube, se2 goals.
# Budget: 12 trials x 1500 steps (two at a time, one core each) plus 20 episodes per cell of up to
# 30 steps: about 45-60 minutes on a 2-core CPU machine. At this budget the agents do not learn the
# task (see README "Agents"); the run shows the pipeline and the engines' agreement on the oracle.
name: transfer
description: train on MuJoCo (plain / randomised), evaluate on MuJoCo, PyBullet and SAPIEN
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 10}
observation: {camera_size: 128, n_object_points: 100, n_background_points: 300}
backends: [mujoco, pybullet, sapien]
policies: [hacman_pp, pdqn, scripted, random]
episodes: 20
seed: 0
executor: local
train:
  steps: 1500
  random_steps: 300
  updates_per_step: 1.0
  eval_every: 500
  eval_episodes: 10
  checkpoint_every: 500
  seeds: [0, 1, 2]
  torch_threads: 1
  workers: 2
transfer:
  train_backends: [mujoco]
  episode_lengths: [10, 20, 30]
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
