"""Model forms of an equipment's suspension: the mount law, and the base motion at its two mount lines.

Part of :mod:`model.identify` (its docstring states the conventions).

**Mount laws.** The mounts' complex stiffness over its value ``k_n`` at the
suspension frequency ``f_n`` (``r = f / f_n``):

- ``"viscous"``: a spring and a dashpot, ``k*/k_n = 1 + 2 i zeta r`` (the loss
  grows in proportion to frequency);
- ``"hysteretic"``: rubber, a constant loss factor ``eta = 2 zeta`` with the
  dynamic stiffening causality requires of it (Kramers-Kronig; Kjartansson's
  constant-Q law, *J. Geophys. Res.* 84, 1979):
  ``k*/k_n = r^s (1 + 2 i zeta)``, ``s = (2 / pi) atan(2 zeta)``.

In both, ``f_n = sqrt(k'(f_n) / m) / (2 pi)`` with ``k'`` the storage stiffness
at ``f_n`` and ``zeta = eta(f_n) / 2`` (the viscous ratio dissipating the same
energy per cycle at resonance): the two laws' parameters mean the same thing,
so fits under either can be compared and averaged.

**Model forms.** ``"sdof"``: the equipment's translation on its mounts from
the car-body sensor's motion, ``T(f) = k* / (k* - (2 pi f)^2 m)``.
``"mount_lines"``: the equipment's translation *and* rotation (yaw lateral,
pitch vertical) on its two mount lines at ``x_e -+ a``, each line driven by
the car body's own motion there, ``w_1``, ``w_2``; the translation follows
their mean, the rotation their difference, so the equipment sensor at an arm
``d`` from the centre of gravity reads

    y = T(f; f_n) (w_1 + w_2)/2 + d T(f; f_r) (w_2 - w_1)/(2 a),   f_r = f_n a sqrt(m / I)

and, as the car-body sensor at ``x_s`` reads ``c`` (not the lines' motion), the
estimated response is ``T B_mean + d T_r B_diff`` with ``B`` the ratios of the
lines' motion to the sensor's that the identified car-body model (rigid
motion and flexible modes on the measured bogie frames) gives
(:func:`model.identify.base_motion_ratio`).

**The mode shape's node shift.** The identified model's flexible modes have
the uniform free-free beam's shapes; a real car body's (end masses, door
cut-outs) has its nodes elsewhere, by ~0.1-0.2 m, and with the box near a
node that changes the mode's share of the sensor's and the lines' motion by
tens of % while leaving no residual a fixed ratio could take up. When the
form carries ``shifted`` (the ratios with the modes' shapes at the sensor
and the lines read at ``x - delta``, ``x`` from the front end: a positive
``delta`` moves the nodes ``delta`` towards the rear end),
``delta`` is a third fitted parameter (metres, within
:data:`NODE_SHIFT_BOUND_M`; ``fit.json``'s ``node_shift_m``): its
uncertainty and its correlation with ``f_n`` enter every interval term.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

#: The mount laws a suspension is fitted with.
MOUNT_LAWS = ("viscous", "hysteretic")

#: ``ratio(freqs_hz) -> (nf,)`` complex: a base-motion ratio on any frequencies.
Ratio = Callable[[np.ndarray], np.ndarray]
#: ``shifted(freqs_hz) -> (delta_m -> (B_mean, B_diff))``: the lines' ratios on ``freqs_hz`` with
#: the modes' shapes shifted by ``delta_m`` (the model evaluated once per grid, cheap per shift).
Shifted = Callable[[np.ndarray], Callable[[float], tuple[np.ndarray, np.ndarray]]]
#: Largest node shift a fit may find, m (the shift is a nuisance parameter, bounded).
NODE_SHIFT_BOUND_M = 1.0


def stiffness_ratio(r: np.ndarray, damping_ratio: float, law: str = "viscous") -> np.ndarray:
    """``k*(f) / k_n`` at frequency ratios ``r = f / f_n`` (module docstring)."""
    r = np.asarray(r, dtype=float)
    if law == "viscous":
        return 1.0 + 2j * damping_ratio * r
    if law == "hysteretic":
        s = 2.0 / math.pi * math.atan(2.0 * damping_ratio)
        return np.abs(r) ** s * (1.0 + 2j * damping_ratio)
    raise ValueError(f"law={law!r} is not one of {MOUNT_LAWS}")


def transmissibility(
    freqs_hz: np.ndarray | float, frequency_hz: float, damping_ratio: float, law: str = "viscous"
) -> np.ndarray:
    """Base-excited transmissibility ``k* / (k* - w^2 m)`` of a mass on mounts of ``law``."""
    r = np.asarray(freqs_hz, dtype=float) / frequency_hz
    k = stiffness_ratio(np.where(r == 0.0, 1.0, r), damping_ratio, law)
    return np.where(r == 0.0, 1.0 + 0j, k / (k - r**2))  # T(0) = 1: the static limit


@dataclass(frozen=True)
class MountForm:
    """How a suspension fit models the equipment and its base motion (module docstring).

    Attributes
    ----------
    law : str
        One of :data:`MOUNT_LAWS`.
    mean_ratio : callable or None
        ``B_mean(f)``: the mount lines' mean motion over the car-body sensor's;
        None: the sensor's motion is the base (``"sdof"``).
    diff_ratio : callable or None
        ``B_diff(f)``: ``(w_2 - w_1) / (2 a)`` over the sensor's motion, 1/m.
    arm_m : float
        The equipment sensor's distance from the centre of gravity along the car body, m.
    rotation_ratio : float
        ``f_r / f_n = a sqrt(m / I)`` of the rotation on the two lines.
    shifted : callable or None
        The ratios as functions of the modes' node shift (module docstring,
        :data:`Shifted`); with it the fit has the shift as a third parameter and
        ``mean_ratio``, ``diff_ratio`` are its values at no shift.
    """

    law: str = "viscous"
    mean_ratio: Ratio | None = None
    diff_ratio: Ratio | None = None
    arm_m: float = 0.0
    rotation_ratio: float = math.sqrt(3.0)
    shifted: Shifted | None = None

    @property
    def name(self) -> str:
        """``fit.json``'s ``model_form``: ``"sdof"``, ``"mount_lines"`` (the lines' motion) or
        ``"mount_lines_shifted"`` (with the node shift fitted)."""
        if self.mean_ratio is None:
            return "sdof"
        return "mount_lines" if self.shifted is None else "mount_lines_shifted"

    @property
    def n_nuisance(self) -> int:
        """Parameters the fit has beyond ``(ln f_n, ln zeta)``: the node shift, when ``shifted``."""
        return 0 if self.shifted is None else 1

    def with_law(self, law: str) -> MountForm:
        return replace(self, law=law)

    def response(self, fine_hz: np.ndarray) -> Callable[..., np.ndarray]:
        """``(f_n, zeta[, delta_m]) -> (nf,)`` the estimated response on ``fine_hz``.

        The ratios are evaluated once (per shift asked for, with ``shifted``).
        """
        by_shift = self.shifted(fine_hz) if self.shifted is not None else None
        fixed = self._fixed_ratios(fine_hz) if by_shift is None else None
        rot = self.arm_m != 0.0 and (self.diff_ratio is not None or by_shift is not None)

        def h(frequency_hz: float, damping_ratio: float, delta_m: float = 0.0) -> np.ndarray:
            mean, diff = fixed if by_shift is None else by_shift(delta_m)
            out = transmissibility(fine_hz, frequency_hz, damping_ratio, self.law) * mean
            if rot and diff is not None:
                fr = frequency_hz * self.rotation_ratio
                t_r = transmissibility(fine_hz, fr, damping_ratio, self.law)
                out = out + t_r * diff * self.arm_m
            return out

        return h

    def _fixed_ratios(self, fine_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        mean = (
            np.ones(fine_hz.size, complex) if self.mean_ratio is None else self.mean_ratio(fine_hz)
        )
        diff = None if self.diff_ratio is None else self.diff_ratio(fine_hz)
        return mean, diff


def rotation_ratio(mass_kg: float, inertia_kg_m2: float, half_length_m: float) -> float:
    """``f_r / f_n = a sqrt(m / I)`` of a body on two mount lines ``2a`` apart (half the stiffness each)."""
    return half_length_m * math.sqrt(mass_kg / inertia_kg_m2)
