"""The robustness campaign (``pnmpc campaign``): Monte-Carlo over model error, sensor noise and
bias, actuator faults and command delay, every controller on the same sampled plants, on Dask.

``spec`` (the YAML spec), ``sampling`` (spec to rows, row to settings and replay command),
``run`` (the task and the Dask driver), ``table`` (the Parquet table), ``report`` (report.md
and its figures). ROS-free, like the scenario it runs.
"""
