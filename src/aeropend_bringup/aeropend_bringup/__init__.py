"""aeropend_bringup: what a ROS engineer looks for in a ``<robot>_bringup`` package.

It runs the graph of the other three packages (plant, control, msgs_util), so it may
import all of them and none of them imports it:

- ``scenarios/``: the scenario files (also installed under ``share/aeropend_bringup``);
- :mod:`.scenario`: a scenario file run through the real graph (separate processes or
  one), supervised and recorded;
- :mod:`.byhand`: the executables started by hand, killed, restarted (tests, benchmarks);
- :mod:`.cli`: the ``aeropend`` command line (:func:`.cli.build_parser`, :func:`.cli.main`);
- :mod:`.bagtools`: bag post-processing (analysis, export, animation, re-evaluation);
- :mod:`.layout`: Foxglove layouts for a scenario.

The ROS-free studies the command line runs (metrics, the sweep) live in
``aeropend_control`` (:mod:`aeropend_control.metrics`, :mod:`aeropend_control.studies.sweep`).
"""
