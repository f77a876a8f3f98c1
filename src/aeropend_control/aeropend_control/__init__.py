"""aeropend_control: the two papers' controllers, ROS-free, and the ROS nodes around them.

Two kinds of thing, each in its place:

- **Control design, simulation and studies (ROS-free, this level).** Start here to read
  the math.

  - :mod:`aeropend_control.hinf`: Breganon et al. (2021): mixed-sensitivity H∞ design,
    the discrete controller, feedback linearization (eq. 2.2, 3.13-3.18), the π step;
  - :mod:`aeropend_control.switched`: Yamanaka et al. (2024): polytope, LMIs, published
    gains, switching law (one module each, one public API);
  - :mod:`aeropend_control.reference`: the papers' reference profiles;
  - :mod:`aeropend_control.simulation`: the closed loop offline, one case or a batch;
  - :mod:`aeropend_control.metrics`: step, profile and swap metrics on arrays;
  - :mod:`aeropend_control.studies`: the robustness sweep over the parameter box;
  - :mod:`aeropend_control.sampling`, :mod:`aeropend_control.bumpless`,
    :mod:`aeropend_control.windup`: the controller node's cores (pairing and sample and
    hold, who drove the plant, the anti-windup shortfall).

- **ROS nodes**, :mod:`aeropend_control.nodes`: each a thin class over the math, one
  executable each (``hinf``, ``switched``, ``reference``, ``selector``, ``graph``).

The ``aeropend`` command line, the scenarios and the bag tools are in ``aeropend_bringup``.
The plant, the motor and the rig files are in ``aeropend_plant``; topics, bags, inputs and
the shared ``main()`` in ``aeropend_msgs_util``. This file imports nothing, so a node
loads only what it uses; ``aeropend_control.switched`` loads all its modules, cvxpy
included.
"""
