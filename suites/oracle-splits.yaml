# The oracle check: the DoubleBin scripted solution on the three object splits (se2
# goals), 50 episodes per split and engine (results/oracle-splits). The tasks suite runs the
# same rows at 20 episodes, too few to tell 0.85 from 0.9.
name: oracle-splits
description: the DoubleBin oracle on the train, unseen-instance and unseen-category objects, 50 episodes per cell
observation: {camera_size: 128, n_object_points: 400, n_background_points: 1000}
backends: [mujoco, pybullet, sapien]
policies: [scripted]
episodes: 50
seed: 0
tasks:
  - {task: DoubleBin-v0, task_options: {object: train}, label: DoubleBin-train-se2}
  - {task: DoubleBin-v0, task_options: {object: unseen_instance}, label: DoubleBin-unseen_instance-se2}
  - {task: DoubleBin-v0, task_options: {object: unseen_category}, label: DoubleBin-unseen_category-se2}
