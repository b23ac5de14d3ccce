"""The paper's scenario without DDS: the MuJoCo plant in closed loop with the core's control
computer, its metrics, its outputs and its figures.

It lives in plant_sim because it is the plant simulation closed around the controller: it needs
MuJoCo (which pnmpc_core must not) and no ROS (which pnmpc_ros adds). The ROS side reuses the
metrics, outputs and figures for runs recorded over DDS.
"""
