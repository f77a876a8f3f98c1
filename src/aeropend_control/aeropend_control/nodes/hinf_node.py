"""hinf: feedback linearization plus the mixed-sensitivity H∞ controller of Breganon 2021.

τ = k_g sin θ + u (eq. 2.2), u = K(z) e with e = r − θ, where K is the published
controller (eq. 3.18) or one synthesized at start-up from the rig's J and b ('central':
the γ = 1 central controller that Matlab's ``hinf`` returned; 'optimal': γ-iteration,
then the central controller just above γ_opt, ``hinf.OPTIMAL_GAMMA_RTOL``;
'integral': ours, with integral action against torque disturbances and model errors,
e = F(z) r − θ with its reference prefilter F, see ``hinf.integral_design``),
discretized at ``rate_hz`` (Tustin by default) and run in double precision.

Anti-windup (``anti_windup``, on by default; see ``controller_node``): while the motor
saturates, its watchdog holds it off or the loop stalls, the state is not advanced
further into the limit (conditional integration), so the slow pole near z = 1 (the
published K's near-integrator) cannot wind up; while the motors deliver, nothing changes.
It costs a subscription to ``applied_torque``. Why it is on, and why not the bumpless
``track`` as anti-windup: docs/notes/controllers.md.
"""

from __future__ import annotations

from aeropend_msgs_util.runtime.params import Spec
from aeropend_msgs_util.runtime.spin import node_main

from .. import hinf
from .controller_node import ControllerNode


class HinfNode(ControllerNode):
    """The H∞ controller node: Breganon 2021's feedback-linearized loop (eq. 2.2, 3.18)."""

    ANTI_WINDUP = True  # (compute passes self.limited on)

    def __init__(self, **kwargs):
        super().__init__('hinf', **kwargs)
        p = self.declare_validated(
            [
                Spec(
                    'design',
                    'published',
                    'H-infinity controller: published (eq. 3.18), '
                    'central (synthesized, gamma = 1), optimal (just above gamma_opt), integral '
                    '(integral action, reference prefilter) or robust (issue 21: PIDF tuned on '
                    'the H-infinity norms and margins, reference model)',
                    choices=hinf.DESIGN_NAMES,
                    read_only=True,
                ),
                Spec(
                    'discretization',
                    'tustin',
                    'continuous-to-discrete method',
                    choices=('tustin', 'zoh'),
                    read_only=True,
                ),
                Spec(
                    'prefilter',
                    'design',
                    "reference prefilter: the design's own, model (F = T_d / T, T_d 4th "
                    "order), zeros (cancels K's slow zeros) or none",
                    choices=hinf.PREFILTER_KINDS,
                    read_only=True,
                ),
                Spec('feedback_linearization', True, 'add k_g sin(theta) to the output (eq. 2.2)'),
            ]
        )
        self.design = hinf.design(p['design'], self.rig.J, self.rig.b, p['prefilter'])
        self.controller = hinf.FeedbackLinearizedHinf(
            self.design,
            self.rig.k_g if p['feedback_linearization'] else 0.0,
            self.dt,
            p['discretization'],
        )
        self.get_logger().info(
            f"H-infinity '{self.design.name}' (gamma = {self.design.gamma}) for "
            f'{self.rig.name}, {p["discretization"]} at {1.0 / self.dt:g} Hz'
        )
        self.start()

    def on_change(self, changed):
        """Apply accepted changes; ``feedback_linearization`` sets the controller's k_g."""
        super().on_change(changed)
        if 'feedback_linearization' in changed:
            self.controller.k_g = self.rig.k_g if changed['feedback_linearization'] else 0.0

    def track(self, tau_applied: float) -> None:
        """Steer the state so that the last output is ``tau_applied`` (bumpless transfer)."""
        self.controller.track(tau_applied, self.last_theta)

    def compute(self, t_ns: int, theta: float, r: float) -> float:
        """Return τ = k_g sin θ + K(z) e at this sample (eq. 2.2), limited by anti-windup."""
        return self.controller.command(theta, r, self.limited)


def main(args=None):
    """Run the hinf node until shutdown."""
    return node_main(HinfNode, args)


if __name__ == '__main__':
    main()
