"""aeropend_control: the two papers' controllers, ROS-free, and the ROS nodes and tools
around them. Three kinds of thing, each in its place:

- **Control design and simulation (ROS-free, this level).** Start here to read the math.

  - :mod:`aeropend_control.hinf`: Breganon et al. (2021): mixed-sensitivity H∞ design,
    the discrete controller, feedback linearization (eq. 2.2, 3.13-3.18), the π step;
  - :mod:`aeropend_control.switched`: Yamanaka et al. (2024): polytope, LMIs, published
    gains, switching law (one module each, one public API);
  - :mod:`aeropend_control.reference`: the papers' reference profiles;
  - :mod:`aeropend_control.simulation`: the closed loop offline, one case or a batch.

- **ROS nodes**, :mod:`aeropend_control.nodes`: each a thin class over the math, one
  executable each (``hinf``, ``switched``, ``reference``, ``selector``, ``graph``).

- **Tools**, :mod:`aeropend_control.tools`: the ``aeropend`` command line and what it
  runs: scenarios, the by-hand graph, sweeps, bag analysis, export, re-evaluation,
  animation, Foxglove layouts.

The plant, the motor and the rig files are in ``aeropend_plant``; topics, bags, inputs and
the shared ``main()`` in ``aeropend_msgs_util``. This file imports nothing, so a node
loads only what it uses; ``aeropend_control.switched`` loads all its modules, cvxpy
included.
"""
