# The default `make run` suite. Until the learning agents land it evaluates the scripted oracle
# and the random policy; it grows into training when they do.
name: doublebin
description: DoubleBin (cube, se2 goals) on MuJoCo; scripted oracle and random baseline
task: DoubleBin-v0
task_options: {object: cube5, goal_mode: se2, episode_length: 10}
backends: [mujoco]
policies: [scripted, random]
episodes: 30
seed: 0
