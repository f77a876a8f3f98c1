"""Robustness sweep (ROS-free batch study, Yamanaka 2024 Sec. 2 intervals).

The nonlinear plant (eq. 1) at every corner of the parameter box L1, L2, m1, m2, I, b
(2^6 = 64 corners) and at N random draws inside it, each under every controller:

- ``switched-published``: eq. 15 gains, for each of the three u0 values (nominal eq. 16,
  u0min = 0.0397, u0max = 0.1047 N·m);
- ``switched-designed``: gains from our LMI design on the same polytope, same three u0;
- ``hinf``: feedback linearization with the *nominal* k_g plus the central H∞ controller
  designed for the nominal J, b (Breganon's weights), for the single-propeller rig;
- ``hinf-integral``: the same with the integral H∞ design (``hinf.integral_design``,
  its reference prefilter included).

The controllers are designed for the nominal rig and do not know the corner they run on.
Each run starts at rest at the first reference (so the initial transient, reported by the
scenarios, does not mask the robustness question) and follows eq. 17 for ``duration``
seconds; the table gives the worst overshoot and 2 % settling time over the reference
steps, and the worst error at the end of a segment.
"""

from __future__ import annotations

import itertools
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from aeropend_plant.rig import Rig, rig_from_params

from . import hinf, switched
from .metrics import profile_metrics
from .reference import make_profile

UNCERTAIN = ('L1', 'L2', 'm1', 'm2', 'I', 'b')
EQ17 = ([10.0, 20.0, 30.0, 40.0], [0.5235, 0.3490, 0.5235, 0.3490], 0.3490)


def corner_rigs(rig: Rig) -> list[Rig]:
    """The 2^6 corners of the parameter box (``*_range`` of the rig file)."""
    out = []
    for ends in itertools.product((0, 1), repeat=len(UNCERTAIN)):
        params = dict(rig.params, name=f'{rig.name}-corner', model=rig.model)
        for key, end in zip(UNCERTAIN, ends):
            params[key] = params[f'{key}_range'][end]
        out.append(rig_from_params(params))
    return out


def random_rigs(rig: Rig, n: int, seed: int = 0) -> list[Rig]:
    """n rigs with parameters drawn uniformly inside the box."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        params = dict(rig.params, name=f'{rig.name}-draw', model=rig.model)
        for key in UNCERTAIN:
            lo, hi = params[f'{key}_range']
            params[key] = float(rng.uniform(lo, hi))
        out.append(rig_from_params(params))
    return out


class HinfLoop:
    """τ = k_g sin θ + K(z)(F(z) r − θ) with the nominal k_g, shaped like
    SwitchedController (F: the design's prefilter, at rest at the first reference)."""

    def __init__(self, nominal: Rig, dt: float, design: str = 'central'):
        d = hinf.design(design, nominal.J, nominal.b)
        self.k_g, self.dt = nominal.k_g, dt
        self.K = hinf.DiscreteController(*hinf.discretize(d, dt))
        self.F = hinf.ReferencePrefilter(d, dt)

    def step(self, theta, omega, r):
        return self.k_g * math.sin(theta) + self.K.step(self.F.step(r) - theta), 0


U0S = (('nominal', None), ('u0min', switched.U0_MIN), ('u0max', switched.U0_MAX))
CONTROLLERS = ('switched-published', 'switched-designed', 'hinf', 'hinf-integral')
_HINF = {'hinf': 'central', 'hinf-integral': 'integral'}
_designs: dict = {}   # filled by sweep() before the pool forks; workers inherit it


def make_controller(name: str, u0: float | None, nominal: Rig, dt: float):
    if name in _HINF:
        return HinfLoop(nominal, dt, _HINF[name])
    if name not in _designs:
        _designs[name] = (switched.published_design() if name == 'switched-published'
                          else switched.design_for_rig(nominal))
    return switched.SwitchedController(_designs[name], u0=u0, dt=dt)


@dataclass(frozen=True)
class Case:
    controller: str
    u0: str
    corner: str
    overshoot: float | None
    settling: float | None
    final_error: float


def _run(job) -> Case:
    name, u0_label, u0, nominal, rig, duration, dt, label = job
    times, values, initial = EQ17
    keep = [i for i, t in enumerate(times) if t < duration]
    profile = make_profile([times[i] for i in keep], [values[i] for i in keep], initial)
    controller = make_controller(name, u0, nominal, dt)
    res = switched.simulate(rig, controller, profile.value, duration, dt, theta_init=initial)
    steps = profile_metrics(res.t, res.theta, res.r, band=0.02)
    over = [s['overshoot_percent'] for s in steps]
    settle = [s['settling_time'] for s in steps]
    ends = [abs(res.r[i - 1] - res.theta[i - 1])
            for i in list(np.flatnonzero(np.diff(res.r)) + 1) + [len(res.t)]]
    return Case(name, u0_label, label, max(over) if over else None,
                None if any(s is None for s in settle) else (max(settle) if settle else None),
                float(max(ends)))


def sweep(rig: Rig, n_random: int = 0, duration: float = 20.0, dt: float = 1e-3,
          seed: int = 0, workers: int = 2, corners: bool = True,
          names: tuple[str, ...] = CONTROLLERS) -> list[Case]:
    """Every controller × u0 × (64 corners + n_random draws), in ``workers`` processes."""
    if rig.model != 'counterweight':
        raise ValueError(f"the sweep needs a rig with parameter intervals "
                         f"(yamanaka2024), got '{rig.name}'")
    plants = [(f'corner {i}', r) for i, r in enumerate(corner_rigs(rig))] if corners else []
    plants += [(f'draw {i}', r) for i, r in enumerate(random_rigs(rig, n_random, seed))]
    for name in names:   # design once, here, so forked workers inherit the designs
        if name not in _HINF:
            make_controller(name, None, rig, dt)
    jobs = [(name, lab, u0, rig, plant, duration, dt, label)
            for name in names
            for lab, u0 in (U0S if name not in _HINF else (('-', None),))
            for label, plant in plants]
    if workers > 1 and len(jobs) > 1:
        import multiprocessing
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('fork')) as pool:
            return list(pool.map(_run, jobs, chunksize=4))
    return [_run(j) for j in jobs]


def worst_cases(cases: list[Case]) -> list[dict]:
    """Per controller and u0: worst overshoot, settling and final error, and where."""
    rows = []
    keys = sorted({(c.controller, c.u0) for c in cases})
    for key in keys:
        group = [c for c in cases if (c.controller, c.u0) == key]
        worst_os = max(group, key=lambda c: -1 if c.overshoot is None else c.overshoot)
        unsettled = [c for c in group if c.settling is None]
        worst_st = unsettled[0] if unsettled else max(group, key=lambda c: c.settling)
        worst_err = max(group, key=lambda c: c.final_error)
        rows.append(dict(controller=key[0], u0=key[1], runs=len(group),
                         worst_overshoot_percent=worst_os.overshoot,
                         worst_overshoot_at=worst_os.corner,
                         worst_settling_s=worst_st.settling, worst_settling_at=worst_st.corner,
                         unsettled=len(unsettled), worst_final_error=worst_err.final_error))
    return rows
