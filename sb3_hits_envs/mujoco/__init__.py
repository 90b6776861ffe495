"""
The MuJoCo environments, each in its own module so that importing one loads only its dependencies: ``pendulum`` and
``ur5`` (on this folder's ``assets/``), ``ant_four_rooms`` (gymnasium-robotics' AntMaze), ``ball_in_cup``
(dm-control's suite); ``mujoco_env`` holds their shared model loading, stepping and rendering.
"""
