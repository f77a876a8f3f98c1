"""ROS-free studies over the designs and the simulator.

:mod:`.sweep`: the robustness study over the Yamanaka 2024 parameter box (cases, chunks,
table, figure, Dask).
"""
