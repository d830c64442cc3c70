# Seconds: two episodes of each oracle policy on MuJoCo, tiny point clouds.
name: smoke
description: CLI smoke run (seconds)
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 4}
observation: {camera_size: 64, n_object_points: 64, n_background_points: 128}
backends: [mujoco]
policies: [scripted, random]
episodes: 2
seed: 0
