name: oracle
description: scripted oracle and random policy on DoubleBin (cube, se2), MuJoCo
task: DoubleBin-v0
task_options:
  object: cube5
  goal_mode: se2
  episode_length: 10
observation:
  camera_size: 128
  n_object_points: 400
  n_background_points: 1000
backends:
- mujoco
policies:
- scripted
- random
episodes: 100
seed: 1000
