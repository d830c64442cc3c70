# The task library check: the scripted solution of all six tasks on all three engines, one
# summary.json (results/tasks). DoubleBin on the cube with se2 goals is the headline row; the other
# object splits and se3 goals are reported too (the oracle cannot flip objects for se3 goals).
name: tasks
description: scripted solutions of the six tasks on MuJoCo, PyBullet and SAPIEN
observation: {camera_size: 128, n_object_points: 400, n_background_points: 1000}
backends: [mujoco, pybullet, sapien]
policies: [scripted]
episodes: 20
seed: 0
tasks:
  - {task: DoubleBin-v0, task_options: {object: cube5, goal_mode: se2}, label: DoubleBin-cube-se2}
  - {task: DoubleBin-v0, task_options: {object: cube5, goal_mode: se3}, label: DoubleBin-cube-se3}
  - {task: DoubleBin-v0, task_options: {object: train}, label: DoubleBin-train-se2}
  - {task: DoubleBin-v0, task_options: {object: unseen_instance}, label: DoubleBin-unseen_instance-se2}
  - {task: DoubleBin-v0, task_options: {object: unseen_category}, label: DoubleBin-unseen_category-se2}
  - {task: LiftCube-v0}
  - {task: StackCube-v0}
  - {task: PegInsertion-v0}
  - {task: PickPlace-v0}
  - {task: Door-v0}
