"""switched: the robust integral switched controller of Yamanaka 2024 (LMIs, eqs. 10–16).

At start-up it designs the gains K_i and P from the rig's polytope (Theorems 1–2, cvxpy
with Clarabel), or loads the published gains (eq. 15, ``gains:=published``, yamanaka2024
only). At each sample: x̂ = [θ − θ0, θ̂', ξ], σ = argmin_i −x̂ᵀ P B0 K_i x̂ (eq. 14, smallest
index on ties, optional hysteresis band), u = u0 − K_σ x̂. θ' is estimated from the
encoder (the rig has no tachometer). Publishes ``torque_command`` and ``switching_index``.

A design that fails (infeasible LMIs, solver error) leaves the node running but silent,
with the solver's status in the log: the motor watchdog keeps the rod unpowered.

Anti-windup (``anti_windup``, on by default, as hinf's; see ``controller_node``): while
the applied torque falls short of the command, ξ is not integrated further into the
limit (conditional integration, ``switched.SwitchedController``); and the output stays
within ± what the motors give at all (``motor.most_torque``), with ξ conditioned the same
way at that bound. Neither acts on the paper's profile (docs/notes/nodes.md).
"""

from __future__ import annotations

import math

from std_msgs.msg import Int32

from aeropend_msgs_util.runtime.params import ParameterError, Spec
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_plant.motor import most_torque

from .. import switched
from .controller_node import ControllerNode


class SwitchedNode(ControllerNode):
    """The switched controller node: Yamanaka 2024's design and switching law (eq. 14)."""

    ANTI_WINDUP = True  # (compute passes self.limited on)

    def __init__(self, **kwargs):
        super().__init__('switched', **kwargs)
        rig_theta0 = self.rig.theta0 if self.rig.theta0 is not None else math.pi / 4
        p = self.declare_validated(
            [
                Spec(
                    'gains',
                    'designed',
                    'designed: solve the LMIs at start-up; published: eq. 15 (yamanaka2024 only)',
                    choices=('designed', 'published'),
                    read_only=True,
                ),
                Spec(
                    'beta', 2.0, 'decay rate of Theorem 1 [1/s]', min=1e-6, max=1e3, read_only=True
                ),
                Spec(
                    'eta',
                    0.0,
                    'gain-norm bound eta of Theorem 2; 0 = the rig default (11 for yamanaka2024)',
                    min=0.0,
                    max=1e6,
                    read_only=True,
                ),
                Spec(
                    'eta_x',
                    0.0,
                    'bound eta_x of Theorem 2; 0 = the rig default (13)',
                    min=0.0,
                    max=1e6,
                    read_only=True,
                ),
                Spec(
                    'theta0',
                    rig_theta0,
                    'operating point of the linearization [rad]',
                    min=-math.pi,
                    max=math.pi,
                    read_only=True,
                ),
                Spec(
                    'u0_source',
                    'nominal',
                    'feed-forward torque: nominal (eq. 16, '
                    'k_g sin theta0) or given (the u0 parameter)',
                    choices=('nominal', 'given'),
                    read_only=True,
                ),
                Spec(
                    'u0',
                    0.0,
                    'feed-forward torque when u0_source is given [N m]',
                    min=-10.0,
                    max=10.0,
                    read_only=True,
                ),
                Spec(
                    'hysteresis',
                    0.0,
                    "switching hysteresis band (relative to x^T P x); 0 = the paper's law",
                    min=0.0,
                    max=10.0,
                ),
                Spec(
                    'velocity_tau',
                    0.0,
                    "time constant of the theta' estimate [s]; 0 = backward difference",
                    min=0.0,
                    max=1.0,
                    read_only=True,
                ),
            ]
        )
        if p['gains'] == 'published' and self.rig.model != 'counterweight':
            raise ParameterError(
                'gains:=published holds eq. 15, designed for yamanaka2024; '
                f"rig '{self.rig.name}' needs gains:=designed"
            )
        if p['gains'] == 'published' and abs(p['theta0'] - rig_theta0) > 1e-9:
            raise ParameterError(
                f'gains:=published were designed at theta0 = {rig_theta0}; '
                f'theta0 = {p["theta0"]} needs gains:=designed'
            )
        self.index_pub = None
        self.controller = None
        try:
            design = self._design(p)
        except switched.DesignError as exc:
            self.get_logger().error(
                f'switched design failed, not publishing: {exc} (status {exc.status!r})'
            )
            return
        # eq. 16 with this node's rig parameters (a params file may override them)
        u0 = (
            p['u0']
            if p['u0_source'] == 'given'
            else switched.u0_nominal(self.rig.k_g, p['theta0'])
        )
        # Its output bounded by what the motors can give at all (never reached on the
        # paper's profile): on standby, untracked, it once wound up to 369.9 N m.
        most = most_torque(self.rig)
        self.controller = switched.SwitchedController(
            design,
            u0=u0,
            theta0=p['theta0'],
            hysteresis=p['hysteresis'],
            dt=self.dt,
            velocity_tau=p['velocity_tau'],
            u_limits=(-most, most),
        )
        self.get_logger().info(
            f"switched '{p['gains']}' gains for {self.rig.name}: {len(design.gains)} "
            f'vertices, beta = {design.beta:g}, theta0 = {p["theta0"]:.4f} rad, '
            f'u0 = {u0:.4f} N m, solver {design.solver}'
        )
        self.index_pub = self.create_publisher(Int32, 'switching_index', CONTROL_QOS)
        self._index = Int32()
        self.start()

    def _design(self, p):
        eta = p['eta'] or None
        eta_x = p['eta_x'] or None
        if p['gains'] == 'published':
            kw = {} if eta is None else {'eta': eta}
            if eta_x is not None:
                kw['eta_x'] = eta_x
            return switched.published_design(beta=p['beta'], theta0=p['theta0'], **kw)
        return switched.design_for_rig(
            self.rig, theta0=p['theta0'], beta=p['beta'], eta=eta, eta_x=eta_x
        )

    def on_change(self, changed):
        """Apply accepted changes; a new ``hysteresis`` goes to the running controller."""
        super().on_change(changed)
        if 'hysteresis' in changed and self.controller is not None:
            self.controller.hysteresis = float(changed['hysteresis'])

    def track(self, tau_applied: float) -> None:
        """Make the last output equal ``tau_applied`` (bumpless transfer, anti-windup)."""
        self.controller.track(tau_applied)

    def compute(self, t_ns: int, theta: float, r: float) -> float:
        """Return the torque command at a sample and publish the switching index σ."""
        u, sigma = self.controller.step(theta, None, r, self.limited)
        self._index.data = sigma
        self.index_pub.publish(self._index)
        return u


def main(args=None):
    """Run the switched controller node until shutdown."""
    return node_main(SwitchedNode, args)


if __name__ == '__main__':
    main()
