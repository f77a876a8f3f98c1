"""Mixed-sensitivity H-infinity design of Breganon et al. (2021), Sec. 2-4 (ROS-free).

The feedback-linearized plant Gn (eqs. 2.2-2.4, 2.15), the weights (eq. 3.16), the
augmented plant and T_zw = [W1 S; W2 K S] (eqs. 3.13-3.15, 3.17), the synthesized and the
printed controller K (eq. 3.18), our integral design, and what the hinf node runs: K
discretized (:func:`discretize`), its reference prefilter F and feedback linearization
around them (:class:`FeedbackLinearizedHinf`). python-control and slycot are imported only
by what synthesizes, interconnects or measures a design, so a node running the published
K starts on numpy and scipy.linalg alone. Why the synthesis plant is regularized, why
'optimal' is the central controller just above gamma_opt, and what was measured:
``docs/notes/hinf.md``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import non_negative as _non_negative
from aeropend_msgs_util.checks import positive as _positive

if TYPE_CHECKING:  # (imported at run time by what needs it: see discretize)
    import control

__all__ = [
    'HinfDesign',
    'DiscreteController',
    'weights',
    'nominal_plant',
    'augmented_plant',
    'published_design',
    'synthesize',
    'design',
    'mixed_sensitivity_norm',
    'discretize',
    'linear_step',
    'ReferencePrefilter',
    'FeedbackLinearizedHinf',
    'disturbance_augmented_plant',
    'integral_design',
    'four_block_norm',
    'loop_figures',
    'DESIGN_NAMES',
    'PREFILTER_KINDS',
    'with_prefilter',
    'SYNTHESIS_METHODS',
    'DISCRETIZATION_METHODS',
]

DESIGN_NAMES = ('published', 'central', 'optimal', 'integral', 'robust')
#: a design's reference prefilter: its own ('design'), the reference model F = T_d / T
#: ('model', :func:`aeropend_control.robust.reference_model_prefilter`), the integral
#: design's zero-cancelling one ('zeros'), or none
PREFILTER_KINDS = ('design', 'model', 'zeros', 'none')
#: integral design: weight of the input disturbance against the reference [N m per rad]:
#: a fifth of a newton metre (22 % of k_g) weighs as much as a radian of reference (0.1:
#: 10 s to settle within 1 mrad under the gravity mismatch; 0.3: 3° less phase margin)
DISTURBANCE_WEIGHT = 0.2
#: integral design: the central controller at this many times gamma_opt
INTEGRAL_BACKOFF = 1.1
#: 'optimal': the central controller at (1 + this) gamma_opt. At eps = 1e-5 the mode at
#: -eps then agrees across OpenBLAS kernels to 2.4e-4 eps (rtol 1e-5: 3.4e-3 eps; at
#: gamma_opt itself its sign flips), the fast pole is at -1.4e4 rad/s (-3e7 at gamma_opt),
#: gamma and the norm keep the digits printed (0.04717), the gain margin drops 0.04 dB.
#: Matlab's hinfsyn default (RelTol 1e-2) would cost 1 % of gamma and 3 dB of gain margin.
OPTIMAL_GAMMA_RTOL = 1e-4
SYNTHESIS_METHODS = ('central', 'optimal')
DISCRETIZATION_METHODS = ('tustin', 'bilinear', 'zoh', 'foh', 'euler', 'backward_diff')

# Eq. 3.18 (Breganon et al. 2021): the controller printed in the paper.
_AC_318 = np.array(
    [
        [-8.85, -3.798, 32.06, -23.47],
        [-1.24, -0.6144, 5.28, -3.909],
        [0.923, 0.9955, -10.64, 10.21],
        [-1.383, 0.2054, 1.114, -6.558],
    ]
)
_BC_318 = np.array([[0.05739], [-1.342], [-0.6846], [-0.6302]])
_CC_318 = np.array([[1.372, 0.6096, -5.165, 3.776]])
_DC_318 = np.array([[0.0]])


# --------------------------------------------------------------------------- checks
def _slycot_message(exc: Exception) -> str:
    """One-line text of a slycot exception (its docstring-derived message is multi-line)."""
    text = ' '.join(str(exc).split())
    info = getattr(exc, 'info', None)
    return f'info={info}: {text}' if info is not None else text


# --------------------------------------------------------------------------- model
def weights() -> tuple[control.TransferFunction, control.TransferFunction]:
    """Return the weighting functions of eq. 3.16.

    Returns
    -------
    w1, w2 : control.TransferFunction
        W1 = 0.1125/(s+0.0025) and W2 = (0.27 s+5.4)/(s+50).
    """
    import control

    w1 = control.tf([0.1125], [1.0, 0.0025])
    w2 = control.tf([0.27, 5.4], [1.0, 50.0])
    return w1, w2


def nominal_plant(J: float, b: float, eps: float = 0.0) -> control.TransferFunction:
    """Return the feedback-linearized plant Gn(s) = (1/J) / ((s + b/J)(s + eps)).

    Eq. 2.4 (eq. 2.15 with the paper's numbers).

    Parameters
    ----------
    J : float
        Moment of inertia [kg m^2], > 0.
    b : float
        Viscous friction [N m s/rad], > 0.
    eps : float, optional
        0 (default): the true plant of eq. 2.4 (a pure integrator); > 0: the regularized
        synthesis plant, with 1/s replaced by 1/(s + eps).

    Returns
    -------
    control.TransferFunction
    """
    import control

    J = _positive('J', J)
    b = _positive('b', b)
    eps = _non_negative('eps', eps)
    a = b / J
    return control.tf([1.0 / J], [1.0, a + eps, a * eps])


def augmented_plant(J: float, b: float, eps: float) -> control.StateSpace:
    """Return the mixed-sensitivity augmented plant P(s) of eq. 3.13 (no W3).

    Built with ``control.augw``. Inputs [w, u], outputs [z1, z2, e] with z1 = W1 (w - G u),
    z2 = W2 u, e = w - G u, G = :func:`nominal_plant` (J, b, eps). Equivalent (up to a state
    transformation) to the ``augtf`` realization printed as eq. 3.17 when ``eps = 0``.

    Parameters
    ----------
    J, b, eps : float
        As for :func:`nominal_plant`.

    Returns
    -------
    control.StateSpace
    """
    import control

    w1, w2 = weights()
    g = nominal_plant(J, b, eps)
    with warnings.catch_warnings():
        # python-control 0.10 augw() still calls the deprecated connect().
        warnings.simplefilter('ignore', FutureWarning)
        p = control.augw(g, w1, w2)
    return control.ss(p)


# --------------------------------------------------------------------------- designs
@dataclass(frozen=True, eq=False)
class HinfDesign:
    """A SISO controller K(s) = Cc (sI - Ac)^-1 Bc + Dc acting on e = r - theta.

    Parameters
    ----------
    name : str
        What the design is (:data:`DESIGN_NAMES`, or 'prefilter', ...).
    A, B, C, D : numpy.ndarray
        The realization, (n, n), (n, 1), (1, n), (1, 1); stored as float64, finite.
    gamma : float or None
        The gamma used by the synthesis: the bound passed to sb10fd (for ``optimal``
        (1 + :data:`OPTIMAL_GAMMA_RTOL`) gamma_opt, for ``integral``
        :data:`INTEGRAL_BACKOFF` gamma_opt); None for the published eq. 3.18 controller
        (its achieved norm is what :func:`mixed_sensitivity_norm` computes).
    prefilter : HinfDesign or None, optional
        A filter F(s) of the reference, u = K (F r - θ), or None (u = K (r - θ)).

    Raises
    ------
    ValueError
        If the matrices are not SISO-shaped or not finite.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    gamma: float | None
    prefilter: HinfDesign | None = None

    def __post_init__(self) -> None:
        a = np.array(self.A, dtype=np.float64, ndmin=2)
        b = np.array(self.B, dtype=np.float64, ndmin=2)
        c = np.array(self.C, dtype=np.float64, ndmin=2)
        d = np.array(self.D, dtype=np.float64, ndmin=2)
        n = a.shape[0]
        if a.shape != (n, n) or b.shape != (n, 1) or c.shape != (1, n) or d.shape != (1, 1):
            raise ValueError(
                'HinfDesign must be SISO: A (n,n), B (n,1), C (1,n), D (1,1); got '
                f'{a.shape}, {b.shape}, {c.shape}, {d.shape}'
            )
        for label, m in (('A', a), ('B', b), ('C', c), ('D', d)):
            if not np.all(np.isfinite(m)):
                raise ValueError(f'HinfDesign.{label} has non-finite entries')
        object.__setattr__(self, 'A', a)
        object.__setattr__(self, 'B', b)
        object.__setattr__(self, 'C', c)
        object.__setattr__(self, 'D', d)
        if self.gamma is not None:
            object.__setattr__(self, 'gamma', float(self.gamma))

    def ss(self) -> control.StateSpace:
        """Return the controller as a continuous-time ``control.StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)


def published_design() -> HinfDesign:
    """Return the controller printed in the paper, eq. 3.18 (gamma None: not given there)."""
    return HinfDesign('published', _AC_318, _BC_318, _CC_318, _DC_318, None)


def _closed_loop(k: control.StateSpace, g: control.StateSpace) -> control.StateSpace:
    """Unity-feedback loop r -> [theta, u] for u = K (r - theta), strictly proper g."""
    import control

    ag, bg, cg = g.A, g.B, g.C
    if np.any(g.D != 0.0):
        raise ValueError('plant must be strictly proper')
    ak, bk, ck, dk = k.A, k.B, k.C, k.D
    nk = ak.shape[0]
    a = np.block([[ag - bg @ dk @ cg, bg @ ck], [-bk @ cg, ak]])
    b = np.vstack([bg @ dk, bk])
    c = np.block([[cg, np.zeros((1, nk))], [-dk @ cg, ck]])
    d = np.vstack([np.zeros((1, 1)), dk])
    return control.ss(a, b, c, d, dt=g.dt)


def _check_stabilizing(
    p: control.StateSpace, k: control.StateSpace, eps: float, what: str
) -> None:
    """Raise RuntimeError unless the loop of ``p`` closed by ``k`` is stable below -eps / 2.

    Every eigenvalue of the loop of the regularized plant must have a real part below
    -eps / 2. The regularization puts the slowest mode of an S/KS loop at about -eps (K cancels the
    plant pole at -eps with a zero; the four-block loop's slowest is W1's -0.0025), so
    half of eps is the margin that mode has of its own: above it, the mode is unstable or
    its computed place is round-off (a controller at gamma_opt: +0.53 eps on one OpenBLAS
    kernel, -3.1 eps on another). A margin of eps / 2 is 2000 times the spread measured
    across kernels at :data:`OPTIMAL_GAMMA_RTOL`.
    """
    slowest = float(np.max(np.linalg.eigvals(p.lft(k).A).real))
    if slowest >= -0.5 * eps:
        raise RuntimeError(
            f'{what} returned a controller that does not stabilize the loop with the margin '
            f'the regularization leaves (slowest closed-loop eigenvalue {slowest:.3g}, not '
            f'below -eps/2 = {-0.5 * eps:.3g}); gamma is probably below gamma_opt, or too '
            f'close to it'
        )


def _central_above_optimum(
    p: control.StateSpace, factor: float
) -> tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Return (gamma, (Ak, Bk, Ck, Dk)): sb10fd's central controller at ``factor`` gamma_opt.

    gamma_opt of ``p`` by ``control.hinfsyn`` (slycot sb10ad). SlycotError propagates.
    """
    import control
    import slycot

    _k, _cl, gamma_opt, _rcond = control.hinfsyn(p, 1, 1)
    gamma = factor * float(gamma_opt)
    ak, bk, ck, dk, _rcond = slycot.sb10fd(
        p.nstates, p.ninputs, p.noutputs, 1, 1, gamma, p.A, p.B, p.C, p.D
    )
    return gamma, (ak, bk, ck, dk)


def synthesize(
    J: float,
    b: float,
    method: str = 'central',
    gamma: float = 1.0,
    eps: float = 1e-4,
    rtol: float = OPTIMAL_GAMMA_RTOL,
) -> HinfDesign:
    """Synthesize K for the augmented plant of eq. 3.13/3.17 with 1/s -> 1/(s+eps).

    Parameters
    ----------
    J, b : float
        As for :func:`nominal_plant`.
    method : {'central', 'optimal'}, optional
        'central': slycot ``sb10fd`` at the given ``gamma`` (the central controller;
        gamma = 1 is what Matlab's ``hinf`` returned as eq. 3.18). 'optimal': gamma_opt by
        gamma iteration with ``control.hinfsyn`` (slycot ``sb10ad``), then the central
        controller at (1 + ``rtol``) gamma_opt (at gamma_opt itself the controller is on
        the edge of stability: ``docs/notes/hinf.md``).
    gamma : float, optional
        The bound for 'central'; validated but not used by 'optimal'.
    eps : float, optional
        The regularization of the plant integrator (SLICOT rejects 0).
    rtol : float, optional
        'optimal': how far above gamma_opt.

    Returns
    -------
    HinfDesign
        With the gamma used.

    Raises
    ------
    ValueError
        For an unknown method or non-positive / non-finite J, b, gamma, eps, rtol.
    RuntimeError
        Carrying slycot's message if the synthesis fails, or if the returned controller
        does not stabilize the (regularized) loop with a margin of eps / 2
        (:func:`_check_stabilizing`), which sb10fd does not always report when
        gamma < gamma_opt.
    """
    import slycot
    from slycot.exceptions import SlycotError

    if method not in SYNTHESIS_METHODS:
        raise ValueError(
            f'unknown synthesis method {method!r}; expected one of {SYNTHESIS_METHODS}'
        )
    J = _positive('J', J)
    b = _positive('b', b)
    gamma = _positive('gamma', gamma)
    eps = _positive('eps (regularization of the plant integrator; SLICOT rejects eps = 0)', eps)
    rtol = _positive('rtol', rtol)
    p = augmented_plant(J, b, eps)
    n, m, np_ = p.nstates, p.ninputs, p.noutputs
    if method == 'central':
        try:
            ak, bk, ck, dk, _rcond = slycot.sb10fd(n, m, np_, 1, 1, gamma, p.A, p.B, p.C, p.D)
        except SlycotError as exc:
            raise RuntimeError(
                f'slycot sb10fd failed at gamma={gamma:g} (eps={eps:g}): {_slycot_message(exc)}'
            ) from exc
        result = HinfDesign('central', ak, bk, ck, dk, gamma)
    else:
        try:
            gamma, k = _central_above_optimum(p, 1.0 + rtol)
        except SlycotError as exc:
            raise RuntimeError(
                f'optimal synthesis (hinfsyn, then sb10fd at (1 + {rtol:g}) gamma_opt) failed '
                f'(eps={eps:g}): {_slycot_message(exc)}'
            ) from exc
        result = HinfDesign('optimal', *k, gamma)
    _check_stabilizing(p, result.ss(), eps, f'{method} synthesis (gamma={gamma:g}, eps={eps:g})')
    return result


def disturbance_augmented_plant(
    J: float, b: float, eps: float, wd: float = DISTURBANCE_WEIGHT
) -> control.StateSpace:
    """Return the plant of eq. 3.13 with an input disturbance as a second exogenous input.

    Inputs [r, d, u], outputs [z1, z2, e], where θ = G (u + wd d), e = r - θ, z1 = W1 e,
    z2 = W2 u (W1, W2 of eq. 3.16, G = :func:`nominal_plant` (J, b, eps)). From d:
    z1 = -wd W1 G S d and z2 = -wd W2 T d, the blocks that price an input disturbance.

    Parameters
    ----------
    J, b, eps : float
        As for :func:`nominal_plant`.
    wd : float, optional
        The disturbance's weight [N m per rad], > 0.

    Returns
    -------
    control.StateSpace
    """
    import control

    wd = _positive('wd', wd)
    w1, w2 = weights()
    g = control.ss(nominal_plant(J, b, eps), inputs='p', outputs='theta', name='G')
    blocks = [
        g,
        control.ss(w1, inputs='e', outputs='z1', name='W1'),
        control.ss(w2, inputs='u', outputs='z2', name='W2'),
        control.summing_junction(['u', 'dw'], 'p'),
        control.summing_junction(['r', '-theta'], 'e'),
        control.ss([], [], [], [[wd]], inputs='d', outputs='dw', name='Wd'),
    ]
    return control.interconnect(blocks, inplist=['r', 'd', 'u'], outlist=['z1', 'z2', 'e'])


def _zero_prefilter(k: control.StateSpace, crossover: float) -> HinfDesign | None:
    """Return F(s) with K's slow zeros as its poles, or None if K has none.

    The zeros below the crossover in the left half-plane; unit gain at s = 0.
    """
    import control

    slow = [z for z in k.zeros() if z.real < 0.0 and abs(z) < crossover]
    if not slow:
        return None
    den = np.real(np.poly(slow))
    f = control.ss(control.tf([den[-1]], den))
    return HinfDesign('prefilter', f.A, f.B, f.C, f.D, None)


def integral_design(
    J: float,
    b: float,
    wd: float = DISTURBANCE_WEIGHT,
    backoff: float = INTEGRAL_BACKOFF,
    eps: float = 1e-4,
) -> HinfDesign:
    """Synthesize H∞ with integral action for the feedback-linearized rig.

    γ_opt of :func:`disturbance_augmented_plant` by ``control.hinfsyn``, then slycot
    ``sb10fd``'s central controller at ``backoff`` γ_opt, with the reference prefilter of
    its slow zeros (why: ``docs/notes/hinf.md``).

    Parameters
    ----------
    J, b : float
        As for :func:`nominal_plant`.
    wd : float, optional
        The disturbance's weight (:func:`disturbance_augmented_plant`).
    backoff : float, optional
        How many times gamma_opt, > 1.
    eps : float, optional
        The regularization of the plant integrator.

    Returns
    -------
    HinfDesign
        Named 'integral', with the gamma used and the prefilter.

    Raises
    ------
    ValueError
        For a bad argument.
    RuntimeError
        As :func:`synthesize` does.
    """
    import control
    from slycot.exceptions import SlycotError

    J = _positive('J', J)
    b = _positive('b', b)
    backoff = _positive('backoff', backoff)
    if backoff <= 1.0:
        raise ValueError(
            f'backoff must exceed 1 (the central controller above gamma_opt), got {backoff}'
        )
    eps = _positive('eps', eps)
    p = disturbance_augmented_plant(J, b, eps, wd)
    try:
        gamma, (ak, bk, ck, dk) = _central_above_optimum(p, backoff)
    except SlycotError as exc:
        raise RuntimeError(
            f'integral H-infinity synthesis failed (wd={wd:g}, eps={eps:g}): '
            f'{_slycot_message(exc)}'
        ) from exc
    k = control.ss(ak, bk, ck, dk)
    _check_stabilizing(p, k, eps, f'integral synthesis (gamma={gamma:g}, eps={eps:g})')
    crossover = float(control.margin(control.ss(nominal_plant(J, b)) * k)[3])
    return HinfDesign('integral', ak, bk, ck, dk, gamma, _zero_prefilter(k, crossover))


def design(name: str, J: float, b: float, prefilter: str = 'design') -> HinfDesign:
    """Return the design called ``name``, with the reference prefilter ``prefilter``.

    Parameters
    ----------
    name : str
        One of :data:`DESIGN_NAMES`: 'published' (eq. 3.18; J, b only validated),
        'central' (sb10fd at gamma = 1, eps = 1e-4), 'optimal' (sb10fd at
        (1 + OPTIMAL_GAMMA_RTOL) gamma_opt from hinfsyn, eps = 1e-4), 'integral'
        (:func:`integral_design`) or 'robust'
        (:func:`aeropend_control.robust.robust_design`, issue 21).
    J, b : float
        As for :func:`nominal_plant`.
    prefilter : str, optional
        One of :data:`PREFILTER_KINDS` (:func:`with_prefilter`).

    Returns
    -------
    HinfDesign

    Examples
    --------
    The published controller (eq. 3.18) with its own prefilter, on Breganon's rig:

    >>> from aeropend_control.hinf import design
    >>> from aeropend_plant.rig import load_rig
    >>> rig = load_rig('breganon2021')
    >>> k = design('published', rig.J, rig.b)
    >>> k.name, k.A.shape, k.gamma
    ('published', (4, 4), None)
    """
    if name not in DESIGN_NAMES:
        raise ValueError(f'unknown design {name!r}; expected one of {DESIGN_NAMES}')
    _positive('J', J)
    _positive('b', b)
    if name == 'published':
        result = published_design()
    elif name == 'central':
        result = synthesize(J, b, 'central', gamma=1.0)
    elif name == 'integral':
        result = integral_design(J, b)
    elif name == 'robust':
        # (imported here: robust builds on this module's HinfDesign and plant)
        from .robust import robust_design

        result = robust_design(J, b)
    else:
        result = synthesize(J, b, 'optimal')
    return with_prefilter(result, prefilter, J, b)


def with_prefilter(design: HinfDesign, kind: str, J: float, b: float) -> HinfDesign:
    """Return ``design`` with the reference prefilter ``kind``.

    Parameters
    ----------
    design : HinfDesign
        The controller.
    kind : str
        One of :data:`PREFILTER_KINDS`: 'design' leaves it as it is, 'none' removes it,
        'zeros' is :func:`integral_design`'s (K's slow zeros as poles; none if K has none
        below the crossover), 'model' the reference model F = T_d / T (issue 21).
    J, b : float
        The plant's (:func:`nominal_plant`).

    Returns
    -------
    HinfDesign

    Raises
    ------
    ValueError
        For an unknown kind or a reference model the design cannot take (K not minimum
        phase).
    """
    if kind not in PREFILTER_KINDS:
        raise ValueError(f'unknown prefilter {kind!r}; expected one of {PREFILTER_KINDS}')
    if kind == 'design':
        return design
    if kind == 'none':
        return replace(design, prefilter=None)
    if kind == 'zeros':
        import control

        k = design.ss()
        crossover = float(control.margin(control.ss(nominal_plant(J, b)) * k)[3])
        return replace(design, prefilter=_zero_prefilter(k, crossover))
    from .robust import reference_model_prefilter

    return replace(design, prefilter=reference_model_prefilter(design, J, b))


def mixed_sensitivity_norm(design: HinfDesign, J: float, b: float) -> float:
    """Return ||[W1 S; W2 K S]||_inf (eq. 3.15 without W3) on the TRUE Gn (pure integrator).

    Computed as the lower LFT of :func:`augmented_plant` (J, b, eps=0) with K and
    slycot's ab13dd (``control.linfnorm``).

    Returns
    -------
    float
        The norm, or ``inf`` if K does not stabilize.
    """
    import control

    p0 = augmented_plant(J, b, 0.0)
    t = p0.lft(design.ss())
    if np.max(np.linalg.eigvals(t.A).real) >= 0.0:
        return math.inf
    return float(control.linfnorm(t, tol=1e-10)[0])


def four_block_norm(
    design: HinfDesign, J: float, b: float, wd: float = DISTURBANCE_WEIGHT
) -> float:
    """Return ||T_zw||_inf of :func:`disturbance_augmented_plant` closed by K, on the true Gn.

    The bound the integral design was synthesized for.

    Returns
    -------
    float
        The norm, or ``inf`` if K does not stabilize.
    """
    import control

    t = disturbance_augmented_plant(J, b, 0.0, wd).lft(design.ss())
    if np.max(np.linalg.eigvals(t.A).real) >= 0.0:
        return math.inf
    return float(control.linfnorm(t, tol=1e-10)[0])


def lagged_plant(
    J: float, b: float, motor_lag: float, k_g: float, theta: float
) -> control.TransferFunction:
    """Return the feedback-linearized loop's plant at the angle ``theta`` with a thrust lag T.

    The lag delays the feedback-linearizing torque k_g sin θ too, so gravity is no longer
    cancelled: J θ'' + b θ' = lag(v) + k_g (lag(sin θ) − sin θ). Linearized at ``theta``
    (cos θ* = c), v → θ is 1 / ((T s + 1)(J s² + b s) + c k_g T s): at the top (θ* = π) a
    negative damping k_g T (0.046 N m s at 50 ms, five times b), none at π/2, where this is
    Gn/(T s + 1); at the bottom extra damping.
    """
    import control

    T = _positive('motor_lag', motor_lag)
    den = np.polyadd(
        np.polymul([T, 1.0], [_positive('J', J), _positive('b', b), 0.0]),
        [
            0.0,
            0.0,
            math.cos(_finite('theta', theta)) * _positive('k_g', k_g) * T,
            0.0,
        ],
    )
    return control.tf([1.0], den)


def lagged_top_figures(design: HinfDesign, J: float, b: float, k_g: float, motor_lag: float):
    """Return the figures of the loop at the top (θ* = π) with the thrust lag.

    The top is where the π step and the bias and outage rows hold the rod: ``stable``, the
    closed loop's ``slowest_pole`` (largest real part, 1/s), and if stable the
    :func:`loop_figures` of it (``lagged_plant``).
    """
    import control

    g = control.ss(lagged_plant(J, b, motor_lag, k_g, math.pi))
    k = design.ss()
    s = control.feedback(control.ss([], [], [], [[1.0]]), g * k)
    slowest = float(np.max(s.poles().real))
    out: dict = {'stable': slowest < 0.0, 'slowest_pole': slowest}
    if slowest < 0.0:
        out.update(loop_figures(design, J, b, plant=g))
    return out


def loop_figures(
    design: HinfDesign,
    J: float,
    b: float,
    k_g: float | None = None,
    motor_lag: float = 0.0,
    *,
    plant=None,
) -> dict:
    """Return the margins and sensitivities of the loop L = Gn K on the true Gn (eq. 2.4).

    Every frequency-domain row of issue 21's table (:mod:`aeropend_control.margins` says how
    each is computed and why).

    Parameters
    ----------
    design : HinfDesign
        K, which must stabilize the loop.
    J, b : float
        The plant's (:func:`nominal_plant`).
    k_g : float or None, optional
        Given: also ``kg_error_stable``.
    motor_lag : float, optional
        [s] > 0: the thrust follows the command through 1/(motor_lag s + 1) (a propeller's
        spin-up, issue 21), in every figure; 0 (default): the paper's instantaneous thrust.
        That is Gn/(T s + 1), the loop at θ = π/2: at the top the lagged gravity
        cancellation costs far more (:func:`lagged_top_figures`).
    plant : control.StateSpace or control.TransferFunction, optional
        Another plant in place of Gn (then no ``kg_error_stable``).

    Returns
    -------
    dict
        ``gain_margin_db``: the smallest gain change (in dB, either way: a loop with two
        integrators also goes unstable if its gain drops) that destabilizes, as
        ``control.margin`` reports it; ``gain_margin_up_db`` / ``gain_margin_down_db``: the
        stable range's bounds above and below (None: no gain that way destabilizes);
        ``phase_margin_deg`` at the crossover ``crossover_rad_s``; ``disk_margin`` α (skew
        0) with its ``disk_gain_margin_db`` (±) and ``disk_phase_margin_deg`` (±);
        ``delay_margin_s``; ``S_inf``, ``T_inf``, ``KS_inf`` [N m/rad]: ||S||inf,
        ||T||inf, ||K S||inf (slycot ab13dd); ``K0`` = K(0) [N m/rad] and ``GS0`` =
        |G S(j0)| = 1/|K(0)| [rad per N m], the steady angle error per newton metre of
        constant input disturbance (0 for a K with a pole at 0); with ``k_g`` given,
        ``kg_error_stable``: the largest relative error of the plant's gravity term above
        ``k_g`` (a negative stiffness at θ = π) that keeps the loop stable, up to 1.

    Raises
    ------
    ValueError
        If ``design`` does not stabilize the loop.

    Examples
    --------
    The published controller's loop on Breganon's rig (issue 21's table):

    >>> from aeropend_control.hinf import loop_figures, published_design
    >>> from aeropend_plant.rig import load_rig
    >>> rig = load_rig('breganon2021')
    >>> f = loop_figures(published_design(), rig.J, rig.b)
    >>> print(f"GM {f['gain_margin_db']:.1f} dB, PM {f['phase_margin_deg']:.1f} deg"
    ...       f" at {f['crossover_rad_s']:.2f} rad/s, S_inf {f['S_inf']:.2f}")
    GM 11.1 dB, PM 60.6 deg at 1.59 rad/s, S_inf 1.61
    """
    import control

    from . import margins

    g = control.ss(nominal_plant(J, b)) if plant is None else control.ss(plant)
    if _non_negative('motor_lag', motor_lag) > 0.0:
        g = g * control.ss(control.tf([1.0], [motor_lag, 1.0]))
    k = design.ss()
    loop = g * k
    s = control.feedback(control.ss([], [], [], [[1.0]]), loop)
    if np.max(s.poles().real) >= 0.0:
        raise ValueError(f'design {design.name!r} does not stabilize the loop')
    gm, pm, _wg, wc = control.margin(loop)
    k0 = complex(k(0.0)).real if np.all(np.abs(np.linalg.eigvals(k.A)) > 0) else math.inf
    up, down = margins.gain_margins(g, k)
    alpha, disk_gm, disk_pm = margins.disk_margin(s)
    figures = {
        'gain_margin_db': float(20.0 * np.log10(gm)) if np.isfinite(gm) else math.inf,
        'gain_margin_up_db': up,
        'gain_margin_down_db': down,
        'phase_margin_deg': float(pm),
        'crossover_rad_s': float(wc),
        'disk_margin': alpha,
        'disk_gain_margin_db': disk_gm,
        'disk_phase_margin_deg': disk_pm,
        'delay_margin_s': float(margins.delay_margin(loop)),
        'S_inf': float(control.linfnorm(s, tol=1e-10)[0]),
        'T_inf': margins.peak(control.feedback(loop, 1)),
        'KS_inf': float(control.linfnorm(control.feedback(k, g), tol=1e-10)[0]),
        'K0': abs(k0),
        'GS0': 0.0 if math.isinf(k0) else 1.0 / abs(k0),
    }
    if k_g is not None and plant is None:
        figures['kg_error_stable'] = margins.largest_stable_gravity_error(
            k, J, b, _positive('k_g', k_g), motor_lag=motor_lag
        )
    return figures


# --------------------------------------------------------------------------- discrete
def discretize(
    design: HinfDesign, dt: float, method: str = 'tustin'
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discretize K at sample time ``dt``, bit for bit as ``control.sample_system`` does.

    (It calls ``scipy.signal.cont2discrete``; ``tests/test_hinf.py`` compares.) ``method``
    in :data:`DISCRETIZATION_METHODS`: Tustin (``'tustin'``, ``'bilinear'``), forward and
    backward Euler (``'euler'``, ``'backward_diff'``), all three the generalized bilinear
    transform with α = 1/2, 0, 1 (Zhang, Shi and Chen 2009): Ad = (I − α dt A)⁻¹ (I + (1 −
    α) dt A), Bd = (I − α dt A)⁻¹ dt B, Cd = C (I − α dt A)⁻¹, Dd = D + α C Bd; the
    zero-order hold (``'zoh'``): [[Ad, Bd], [0, I]] = exp(dt [[A, B], [0, 0]]); ``'foh'``
    through python-control. The first two, what the hinf node offers, with scipy.linalg only
    (a node's start-up, issue 26: ``docs/notes/hinf.md``).

    Parameters
    ----------
    design : HinfDesign
        The continuous-time K.
    dt : float
        Sample time [s], > 0.
    method : str, optional
        One of :data:`DISCRETIZATION_METHODS`.

    Returns
    -------
    Ad, Bd, Cd, Dd : numpy.ndarray
        float64 copies.
    """
    dt = _positive('dt', dt)
    if method not in DISCRETIZATION_METHODS:
        raise ValueError(
            f'unknown discretization method {method!r}; expected one of {DISCRETIZATION_METHODS}'
        )
    a, b, c, d = design.A, design.B, design.C, design.D
    n = a.shape[0]
    alpha = _GBT_ALPHA.get(method)
    if alpha is not None:
        from scipy import linalg

        ima = np.eye(n) - alpha * dt * a
        ad = linalg.solve(ima, np.eye(n) + (1.0 - alpha) * dt * a)
        bd = linalg.solve(ima, dt * b)
        cd = linalg.solve(ima.transpose(), c.transpose()).transpose()
        dd = d + alpha * np.dot(c, bd)
    elif method == 'zoh':
        from scipy import linalg

        m = b.shape[1]
        em = np.vstack((np.hstack((a, b)), np.zeros((m, n + m))))
        ms = linalg.expm(dt * em)[:n, :]
        ad, bd, cd, dd = ms[:, :n], ms[:, n:], c, d
    else:
        import control

        kd = control.sample_system(design.ss(), dt, method=method)
        ad, bd, cd, dd = kd.A, kd.B, kd.C, kd.D
    return tuple(np.array(m, dtype=np.float64, copy=True) for m in (ad, bd, cd, dd))  # type: ignore[return-value]


#: the generalized bilinear transform's α of each method that is one
_GBT_ALPHA = {'tustin': 0.5, 'bilinear': 0.5, 'euler': 0.0, 'backward_diff': 1.0}


class DiscreteController:
    """SISO discrete state-space controller, float64, output held (ZOH) between samples.

    ``step(e)`` returns u_k = Cd x_k + Dd e_k, then updates x_{k+1} = Ad x_k + Bd e_k.

    Parameters
    ----------
    Ad, Bd, Cd, Dd : numpy.ndarray
        (n, n), (n, 1) (or (1, n)), (1, n), (1, 1), finite (:func:`discretize`'s).

    Raises
    ------
    ValueError
        If they are not SISO-shaped or not finite.
    """

    def __init__(self, Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, Dd: np.ndarray) -> None:
        a = np.array(Ad, dtype=np.float64, ndmin=2)
        b = np.array(Bd, dtype=np.float64, ndmin=2)
        c = np.array(Cd, dtype=np.float64, ndmin=2)
        d = np.array(Dd, dtype=np.float64, ndmin=2)
        n = a.shape[0]
        if b.shape == (1, n) and n != 1:
            b = b.T
        if a.shape != (n, n) or b.shape != (n, 1) or c.shape != (1, n) or d.shape != (1, 1):
            raise ValueError(
                'DiscreteController is SISO: Ad (n,n), Bd (n,1), Cd (1,n), Dd (1,1); got '
                f'{a.shape}, {b.shape}, {c.shape}, {d.shape}'
            )
        for label, m in (('Ad', a), ('Bd', b), ('Cd', c), ('Dd', d)):
            if not np.all(np.isfinite(m)):
                raise ValueError(f'{label} has non-finite entries')
        self._a, self._b = a, b[:, 0].copy()
        self._c, self._d = c[0, :].copy(), float(d[0, 0])
        self._x: np.ndarray = np.zeros(n, dtype=np.float64)
        self._last: tuple[float, float] | None = None  # (e, u) of the last step

    def track(self, u_applied: float) -> None:
        """Track the command ``u_applied`` that really drove the plant (bumpless transfer).

        The minimum change of the state, already advanced to the next sample, after which
        the next output equals ``u_applied`` as long as the error stays the last one
        (Cd x + Dd e_last = u_applied). Called while another controller drives the plant,
        it keeps this controller's output continuous with the applied command, so taking
        over causes no jump (the alternatives measured: ``docs/notes/hinf.md``).

        Raises
        ------
        ValueError
            If ``u_applied`` is not finite.
        """
        if self._last is None:
            return
        u_applied = float(u_applied)
        if not math.isfinite(u_applied):
            raise ValueError(f'applied command must be finite, got {u_applied!r}')
        e_last, _ = self._last
        residual = u_applied - (float(self._c @ self._x) + self._d * e_last)
        self._x = self._x + self._c * (residual / float(self._c @ self._c))
        self._last = (e_last, u_applied)

    @property
    def state(self) -> np.ndarray:
        """Copy of the current state x_k (float64, shape (n,))."""
        return self._x.copy()

    def reset(self) -> None:
        """Set the state to zero."""
        self._x[:] = 0.0
        self._last = None

    def settle(self, e: float) -> None:
        """Put the state at rest for a constant input ``e``: x = (I - Ad)^-1 Bd e.

        A prefilter then starts at the reference it is given, without a transient.
        """
        n = self._x.size
        self._x = np.linalg.solve(np.eye(n) - self._a, self._b * float(e))
        self._last = None

    def step(self, e: float, limited: int = 0) -> float:
        """Run one sample: return u_k = Cd x_k + Dd e_k, then x_{k+1} = Ad x_k + Bd e_k.

        Parameters
        ----------
        e : float
            The input e_k, finite.
        limited : int, optional
            0, or +1 / -1 (anti-windup, below).

        Returns
        -------
        float
            u_k.

        Notes
        -----
        ``limited`` (+1 or -1): the actuator did not deliver the last command, falling
        short upwards (+1) or downwards (-1): anti-windup by conditional integration. The
        state is not advanced when advancing it would move the output further that way
        (Cd x_{k+1} - Cd x_k of that sign); a step back out of the limit is taken as
        usual. So a stalled loop or a saturated motor does not wind up the controller's
        slow, near-integrating mode, and nothing changes while the motors deliver.
        """
        ek = float(e)
        if not math.isfinite(ek):
            raise ValueError(f'controller input must be finite, got {e!r}')
        cx = float(self._c @ self._x)
        u = cx + self._d * ek
        x_next = self._a @ self._x + self._b * ek
        if not limited or (float(self._c @ x_next) - cx) * limited <= 0.0:
            self._x = x_next
        self._last = (ek, u)
        return u


class ReferencePrefilter:
    """A design's reference prefilter F(z), discretized, or the reference unchanged.

    It starts at rest at the first reference it gets (so a run, a restart or a new timeline
    starts without a jump); a design without one passes the reference through.

    Parameters
    ----------
    design : HinfDesign
        The design whose ``prefilter`` this runs.
    dt : float
        Sample time [s].
    method : str, optional
        One of :data:`DISCRETIZATION_METHODS`.
    """

    def __init__(self, design: HinfDesign, dt: float, method: str = 'tustin') -> None:
        self._f = (
            DiscreteController(*discretize(design.prefilter, dt, method))
            if design.prefilter is not None
            else None
        )
        self._settled = False

    def reset(self) -> None:
        """Start at rest again at the next reference."""
        self._settled = False

    def start_at(self, r: float) -> None:
        """Be at rest at ``r`` now: the next reference, if another, is a step from it."""
        if self._f is not None:
            self._f.settle(r)
            self._settled = True

    def step(self, r: float) -> float:
        """Return F r for this sample."""
        if self._f is None:
            return r
        if not self._settled:
            self.start_at(r)
        return self._f.step(r)


class FeedbackLinearizedHinf:
    """τ = k_g sin θ + K(z)(F(z) r − θ): feedback linearization (eq. 2.2) around K and F.

    The discrete H∞ controller K and its reference prefilter F (a design without one:
    F = 1). What the hinf node computes at each sample, and the H∞ controller of the
    offline loop (``step(theta, omega, r) -> (u, 0)``, one gain, no σ).

    Parameters
    ----------
    design : HinfDesign
        K (and its prefilter).
    k_g : float
        The gravity term's gain [N m] the linearization cancels; 0: K alone on the
        error, the linear loop of Fig. 8.
    dt : float
        Sample time [s].
    method : str, optional
        One of :data:`DISCRETIZATION_METHODS`.
    """

    def __init__(self, design: HinfDesign, k_g: float, dt: float, method: str = 'tustin') -> None:
        self.k_g, self.dt = _finite('k_g', k_g), _positive('dt', dt)
        self.K = DiscreteController(*discretize(design, dt, method))
        self.F = ReferencePrefilter(design, dt, method)

    def gravity(self, theta: float) -> float:
        """Return the feedback-linearizing torque k_g sin θ."""
        return self.k_g * math.sin(theta)

    def command(self, theta: float, r: float, limited: int = 0) -> float:
        """Return the torque for this sample.

        ``limited``: anti-windup, as in :meth:`DiscreteController.step`.
        """
        return self.gravity(theta) + self.K.step(self.F.step(r) - theta, limited)

    def step(self, theta: float, omega: float, r: float) -> tuple[float, int]:
        """Return (torque, 0): the offline loop's controller interface (``omega`` unused)."""
        return self.command(theta, r), 0

    def track(self, tau_applied: float, theta: float) -> None:
        """Track the applied torque (bumpless transfer).

        The applied torque less the feedback-linearizing part at ``theta`` is what K should
        have said (:meth:`DiscreteController.track`).
        """
        self.K.track(tau_applied - self.gravity(theta))

    def reset(self) -> None:
        """Back to rest: K's state at zero, F at rest at the next reference."""
        self.K.reset()
        self.F.reset()


# --------------------------------------------------------------------------- step test
def linear_step(
    design: HinfDesign,
    J: float,
    b: float,
    amplitude: float = np.pi,
    t_final: float = 10.0,
    dt: float | None = None,
    method: str = 'tustin',
) -> dict:
    """Return the step r = amplitude (at t = 0) of the LINEAR loop u = K (r - theta).

    With theta = Gn u. This is the loop of Fig. 8 with exact feedback linearization (eq.
    2.2), so the sin term cancels; the paper reports 3.386 rad / 7.78 % for r = pi (Sec. 4).
    A design's prefilter acts on r (u = K (F r - theta)).

    ``dt is None``: continuous loop on the true Gn (``control.forced_response`` on a
    20001-point grid). Otherwise a sampled loop: Gn ZOH-discretized at ``dt``, K
    discretized with ``method`` and run by :class:`DiscreteController`; the peaks are
    taken at the sample instants.

    Returns
    -------
    dict
        ``peak`` (max theta, rad), ``overshoot_percent`` (100 (peak - amplitude)/amplitude;
        the final value equals the reference because of the plant integrator), ``u_peak``
        (max |u|, N m), and the arrays ``t``, ``theta``, ``u``.
    """
    import control

    J = _positive('J', J)
    b = _positive('b', b)
    t_final = _positive('t_final', t_final)
    amp = float(amplitude)
    if not math.isfinite(amp) or amp == 0.0:
        raise ValueError(f'amplitude must be finite and non-zero, got {amplitude!r}')
    g = control.ss(nominal_plant(J, b, 0.0))
    if dt is None:
        t = np.linspace(0.0, t_final, 20001)
        cl = _closed_loop(design.ss(), g)
        if design.prefilter is not None:
            cl = cl * design.prefilter.ss()
        out = np.asarray(control.forced_response(cl, t, amp * np.ones_like(t)).outputs)
        theta, u = out[0], out[1]
    else:
        dt = _positive('dt', dt)
        if dt > t_final:
            raise ValueError(f'dt={dt} exceeds t_final={t_final}')
        from .simulation import closed_loop

        gd = control.sample_system(g, dt, method='zoh')
        loop = FeedbackLinearizedHinf(design, 0.0, dt, method)
        loop.F.start_at(0.0)  # the step comes from rest at 0, at t = 0
        res = closed_loop.run(
            closed_loop.LinearPlant(gd.A, gd.B, gd.C, dt),
            loop,
            lambda t: amp,
            int(round(t_final / dt)) + 1,
            dt,
        )
        t, theta, u = res.t, res.theta, res.u
    rel = theta / amp
    peak = amp * float(np.max(rel))
    return {
        'peak': peak,
        'overshoot_percent': 100.0 * (float(np.max(rel)) - 1.0),
        'u_peak': float(np.max(np.abs(u))),
        't': t,
        'theta': theta,
        'u': u,
    }
