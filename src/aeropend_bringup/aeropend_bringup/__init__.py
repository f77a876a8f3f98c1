"""The ``aeropend`` command line (:mod:`.cli`) and what it runs, ROS-free where it can be:

- :mod:`.scenario`: a scenario file run through the real graph (separate processes or
  one), recorded; :mod:`.byhand`: the executables started by hand, killed, restarted;
- :mod:`.sweep`: the robustness study over the parameter box (on
  ``aeropend_control.simulation``), locally or on a Dask cluster;
- :mod:`.metrics`: step-response figures from samples; :mod:`.analysis`: series,
  metrics and figures of any bag; :mod:`.export`: a bag as CSV; :mod:`.reevaluate`: a
  controller re-run open loop on a bag's samples;
- :mod:`.animation`: a bag as a GIF; :mod:`.layout`: Foxglove layouts for a scenario.
"""
