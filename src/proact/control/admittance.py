r"""The admittance layer (paper §IV-B, eq. admittance-update; parameters from §V Implementation).

At every low-level tick (500 Hz, Δt = 2 ms) the raw end-effector wrench :math:`w^{ee}_t`
(force N, torque N·m, in the ``ee`` frame) is low-pass filtered and passed through a deadband,
giving :math:`\tilde w^{ee}_t`; a virtual mass-damper integrates it into the admittance velocity

.. math::
    v^{adm}_0 = 0, \qquad
    v^{adm}_{t+1} = M^{-1}(\tilde w^{ee}_t - D\,v^{adm}_t)\,\Delta t + v^{adm}_t,

and the target end-effector twist for the whole-body QP is
:math:`\dot x^{ee,target}_{t+1} = \dot x^{ee,nom}_{t+1} + v^{adm}_{t+1}`. There is no stiffness
term: without external wrench, :math:`v^{adm}` decays to zero with factor
:math:`1 - D_i\Delta t / M_i` per tick.

Twists are (linear m/s, angular rad/s) and wrenches (force, torque), both in ``ee`` coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.errors import InputError
from proact.rates import CONTROL_DT

__all__ = [
    "DEADBAND_MODES",
    "Admittance",
    "AdmittanceLayer",
    "AdmittanceParams",
    "WrenchFilter",
    "deadband",
    "lowpass_alpha",
]

Array = NDArray[np.float64]
DEADBAND_MODES = ("hard", "shrink")
# the six components of a wrench or twist, for the tick's index loops
_SIX = range(6)


def _vector6(name: str, x: ArrayLike) -> Array:
    """``x`` as a finite float (6,) array, else ValueError naming ``name``."""
    a = np.asarray(x, dtype=float)
    if a.shape != (6,):
        raise ValueError(f"{name}: expected shape (6,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite value in {a.tolist()}")
    return a


@dataclass(frozen=True)
class AdmittanceParams:
    """Admittance-layer parameters; defaults are the paper's (§V Implementation).

    Attributes:
        M_diag: diagonal of the virtual mass M, (kg, kg, kg, kg·m², kg·m², kg·m²).
        D_diag: diagonal of the virtual damping D, (N·s/m ×3, N·m·s/rad ×3).
        dt: low-level control time step Δt, s (500 Hz, the UR10e control rate).
        cutoff_hz: cutoff frequency f_c of the first-order wrench low-pass filter, Hz.
        deadband_force: deadband on each force component, N (0 disables it).
        deadband_torque: deadband on each torque component, N·m (0 disables it).
        deadband_mode: ``"hard"`` (default): a component inside the band is zeroed and passes
            unchanged outside it; ``"shrink"``: the continuous shrinkage sign(x)·max(|x| − d, 0).
            The paper says only "deadbands of 5 N"; its Compliance-only row (13.4 N at
            0.445 m/s with D = 25 N·s/m) fits the hard deadband (~25 v) and not shrinkage
            (≥ 5 + 25 v = 16 N) — measured in docs/study.md, "Calibration".
    """

    M_diag: tuple[float, ...] = (2.0, 2.0, 2.0, 0.05, 0.05, 0.05)
    D_diag: tuple[float, ...] = (25.0, 25.0, 25.0, 6.0, 6.0, 6.0)
    dt: float = CONTROL_DT
    cutoff_hz: float = 0.8
    deadband_force: float = 5.0
    deadband_torque: float = 1.0
    deadband_mode: str = "hard"

    def __post_init__(self) -> None:
        if self.deadband_mode not in DEADBAND_MODES:
            raise InputError(
                f"AdmittanceParams.deadband_mode: expected one of {DEADBAND_MODES}, "
                f"got {self.deadband_mode!r}"
            )
        for name in ("M_diag", "D_diag"):
            values = tuple(float(v) for v in np.asarray(getattr(self, name), dtype=float).ravel())
            if len(values) != 6 or not all(math.isfinite(v) and v > 0.0 for v in values):
                raise InputError(
                    f"AdmittanceParams.{name}: expected 6 positive finite values, got {values}"
                )
            object.__setattr__(self, name, values)
        for name in ("dt", "cutoff_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(
                    f"AdmittanceParams.{name}: expected a positive finite value, got {value!r}"
                )
        for name in ("deadband_force", "deadband_torque"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(
                    f"AdmittanceParams.{name}: expected a non-negative finite value, got {value!r}"
                )
        nyquist_hz = 0.5 / self.dt
        if self.cutoff_hz >= nyquist_hz:
            raise InputError(
                f"AdmittanceParams.cutoff_hz: {self.cutoff_hz} Hz is not below the Nyquist "
                f"frequency {nyquist_hz} Hz of dt = {self.dt} s"
            )
        # Explicit Euler on v̇ = M⁻¹(w − D v) multiplies v by (1 − DΔt/M) per tick: it diverges
        # for DΔt/M >= 2 (and oscillates in sign for DΔt/M > 1).
        ratios = [d * self.dt / m for m, d in zip(self.M_diag, self.D_diag, strict=True)]
        if max(ratios) >= 2.0:
            raise InputError(
                f"AdmittanceParams: D_i·dt/M_i = {max(ratios):.3g} >= 2, the discrete admittance "
                f"update is unstable (M_diag={self.M_diag}, D_diag={self.D_diag}, dt={self.dt})"
            )


def lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    r"""Smoothing factor of the first-order low-pass :math:`H(s) = \omega_c/(s + \omega_c)`
    discretised exactly for a zero-order-held input: :math:`\alpha = 1 - e^{-2\pi f_c \Delta t}`.

    The recursion is :math:`y_k = y_{k-1} + \alpha\,(x_k - y_{k-1})`; for f_c = 0.8 Hz and
    Δt = 2 ms, α ≈ 0.010003 (time constant 0.199 s).
    """
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def deadband(x: ArrayLike, width: ArrayLike, mode: str = "hard") -> Array:
    r"""Deadband on each component: ``"hard"`` :math:`x\,[|x| > d]`, ``"shrink"``
    :math:`\mathrm{sign}(x)\max(|x| - d, 0)`.

    Hard (the default, see `AdmittanceParams.deadband_mode`) passes a wrench outside the band
    unchanged, so the person feels the admittance respond to |w|; a filtered force crossing 5 N
    steps :math:`\tilde w` by 5 N in one tick (a 2.5 m/s² admittance acceleration at M = 2 kg,
    smoothed by the 0.8 Hz low-pass before it). Shrinkage is continuous but offsets every
    response by d.
    """
    a = np.asarray(x, dtype=float)
    if mode == "hard":
        return np.where(np.abs(a) > width, a, 0.0)
    if mode == "shrink":
        return np.sign(a) * np.maximum(np.abs(a) - width, 0.0)
    raise InputError(f"deadband: mode must be one of {DEADBAND_MODES}, got {mode!r}")


class WrenchFilter:
    r"""Low-pass then deadband on the 6-D end-effector wrench: :math:`w^{ee}_t \mapsto \tilde
    w^{ee}_t`.

    First-order low-pass at ``params.cutoff_hz`` (see :func:`lowpass_alpha`) on all six
    components, followed by :func:`deadband` with ``deadband_force`` on the forces and
    ``deadband_torque`` on the torques. The filter starts from zero, matching the F/T sensor
    being zeroed before each trial.
    """

    def __init__(self, params: AdmittanceParams | None = None) -> None:
        self.params = params if params is not None else AdmittanceParams()
        self.alpha = lowpass_alpha(self.params.cutoff_hz, self.params.dt)
        self._width = np.array([self.params.deadband_force] * 3 + [self.params.deadband_torque] * 3)
        self._lowpassed = np.zeros(6)

    @property
    def lowpassed(self) -> Array:
        """Low-pass state (before the deadband), (6,), a copy."""
        return self._lowpassed.copy()

    def update(self, wrench_ee: ArrayLike) -> Array:
        """Feed one raw wrench sample (6,) and return the filtered wrench :math:`\\tilde w^{ee}_t`.

        Raises ValueError on a wrong shape or a non-finite value; the state is then unchanged.
        """
        x = _vector6("wrench_ee", wrench_ee)
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked just below
            lowpassed = self._lowpassed + self.alpha * (x - self._lowpassed)
        if not np.all(np.isfinite(lowpassed)):  # finite but huge inputs can overflow
            raise ValueError(f"wrench_ee: filter state overflows with input {x.tolist()}")
        self._lowpassed = lowpassed
        return deadband(lowpassed, self._width, self.params.deadband_mode)

    def reset(self) -> None:
        """Back to the zero state (call after re-zeroing the F/T sensor)."""
        self._lowpassed = np.zeros(6)


class Admittance:
    r"""Virtual mass-damper :math:`v^{adm}_{t+1} = M^{-1}(\tilde w^{ee}_t - D v^{adm}_t)\Delta t +
    v^{adm}_t`.

    State :math:`v^{adm}` (6,), (m/s, rad/s) in the ``ee`` frame, starts at zero.
    """

    def __init__(self, params: AdmittanceParams | None = None) -> None:
        self.params = params if params is not None else AdmittanceParams()
        self._M_inv = 1.0 / np.array(self.params.M_diag)
        self._D = np.array(self.params.D_diag)
        self._v_adm = np.zeros(6)

    @property
    def v_adm(self) -> Array:
        """Current admittance velocity (6,), a copy."""
        return self._v_adm.copy()

    def step(self, wrench_ee_filtered: ArrayLike) -> Array:
        """Advance one tick with the filtered wrench :math:`\\tilde w^{ee}_t`; return v_adm_{t+1}.

        Raises ValueError on a wrong shape or a non-finite value; the state is then unchanged.
        """
        w = _vector6("wrench_ee_filtered", wrench_ee_filtered)
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked just below
            v_next = self._M_inv * (w - self._D * self._v_adm) * self.params.dt + self._v_adm
        if not np.all(np.isfinite(v_next)):
            raise ValueError(
                f"wrench_ee_filtered: admittance state overflows with input {w.tolist()}"
            )
        self._v_adm = v_next
        return v_next.copy()

    @staticmethod
    def target_twist(twist_ee_nominal: ArrayLike, v_adm: ArrayLike) -> Array:
        r"""Target EE twist :math:`\dot x^{ee,target}_{t+1} = \dot x^{ee,nom}_{t+1} +
        v^{adm}_{t+1}`."""
        return _vector6("twist_ee_nominal", twist_ee_nominal) + _vector6("v_adm", v_adm)

    def reset(self) -> None:
        """Back to :math:`v^{adm}_0 = 0`."""
        self._v_adm = np.zeros(6)


def _finite(values: list[float]) -> bool:
    """All entries finite (NaN and inf propagate through a sum; a sum that overflows is looked at
    per entry)."""
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


class AdmittanceLayer:
    """Wrench filter and admittance in one 500 Hz update, the paper's admittance layer.

    ``update(wrench_ee_raw_t, twist_ee_nominal_{t+1})`` returns the target EE twist for the QP.
    Compliance-only control is this layer with a zero nominal twist.

    The update runs on plain floats (six components: cheaper than numpy calls), with the same
    operations in the same order as `WrenchFilter.update` and `Admittance.step`, so the states and
    the result are the same bit for bit (tested).
    """

    def __init__(self, params: AdmittanceParams | None = None) -> None:
        self.params = params if params is not None else AdmittanceParams()
        self.filter = WrenchFilter(self.params)
        self.admittance = Admittance(self.params)
        self._width = self.filter._width.tolist()
        self._hard = self.params.deadband_mode == "hard"
        self._M_inv = self.admittance._M_inv.tolist()
        self._D = self.admittance._D.tolist()

    @property
    def v_adm(self) -> Array:
        """Current admittance velocity (6,), (m/s, rad/s) in ``ee``."""
        return self.admittance.v_adm

    def update(self, wrench_ee_raw: ArrayLike, twist_ee_nominal: ArrayLike) -> Array:
        """One tick: raw EE wrench (6,) (N, N·m) and nominal EE twist (6,) → target EE twist (6,).

        Both inputs are checked before any state changes: a wrong shape or a non-finite value
        raises ValueError and leaves the filter and admittance states as they were.
        """
        wrench = _vector6("wrench_ee_raw", wrench_ee_raw)
        nominal = _vector6("twist_ee_nominal", twist_ee_nominal)
        return self._update(wrench, nominal)

    def _update(self, wrench_ee_raw: Array, twist_ee_nominal: Array) -> Array:
        """`update` for finite float (6,) arrays (the 500 Hz tick has checked them).

        Overflow still raises ValueError, with both states left as they were.
        """
        # component by component over the six (index loops: cheaper than zip at the tick's rate)
        x = wrench_ee_raw.tolist()
        alpha = self.filter.alpha
        # WrenchFilter.update: y = y + α (x - y), then the deadband (`deadband`)
        y = self.filter._lowpassed.tolist()
        lowpassed = [y[j] + alpha * (x[j] - y[j]) for j in _SIX]
        if not _finite(lowpassed):
            raise ValueError(f"wrench_ee: filter state overflows with input {x}")
        width = self._width
        if self._hard:
            filtered = [lowpassed[j] if abs(lowpassed[j]) > width[j] else 0.0 for j in _SIX]
        else:
            filtered = [
                ((lp > 0.0) - (lp < 0.0)) * max(abs(lp) - width[j], 0.0)
                for j, lp in enumerate(lowpassed)
            ]
        # Admittance.step: v = M⁻¹ (w - D v) Δt + v
        dt = self.params.dt
        M_inv, D, v = self._M_inv, self._D, self.admittance._v_adm.tolist()
        v_next = [M_inv[j] * (filtered[j] - D[j] * v[j]) * dt + v[j] for j in _SIX]
        if not _finite(v_next):
            raise ValueError(
                f"wrench_ee_filtered: admittance state overflows with input {filtered}"
            )
        self.filter._lowpassed = np.array(lowpassed)
        v_adm = np.array(v_next)
        self.admittance._v_adm = v_adm
        return twist_ee_nominal + v_adm

    def reset(self) -> None:
        """Reset filter and admittance (start of a trial)."""
        self.filter.reset()
        self.admittance.reset()
