"""One assembly mechanism for every model: bodies, points, spring-dampers, inputs.

A model is a set of *coordinates*: degrees of freedom (DOFs) of bodies that move
freely, and *prescribed inputs* (track irregularity, bogie-frame motion) whose
displacement is given. A :class:`Point` is the displacement of a material
point as a linear combination of coordinates (a row over DOFs and inputs). A
:class:`SpringDamper` between two points (or a point and the ground) adds
``k d^T d`` and ``c d^T d`` with ``d = a - b``; a rigidly attached
:class:`Inertia` adds ``m r^T r`` to the mass matrix; a :class:`ForceInput`
applies a named external force along a point's direction. :func:`assemble`
turns them into

    M q'' + C q' + K q = Ku u + Cu u' + F f,

with ``q`` the DOFs, ``u`` the prescribed displacements and ``f`` the external
forces. The vertical model, the lateral model, several equipment and two-stage
mounts are configurations of these pieces (see :mod:`model.vertical` and
:mod:`model.lateral`), not copies of equations.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .beam import mode_shape
from .params import ModeParams


@dataclass(frozen=True)
class Point:
    """A displacement as ``sum(coefficient * coordinate)``.

    ``terms`` maps coordinate names (DOF or input names) to coefficients (m/m for
    translations, m/rad for rotations, shape values for modal coordinates).
    """

    terms: Mapping[str, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", MappingProxyType(dict(self.terms)))

    def __add__(self, other: Point) -> Point:
        out = dict(self.terms)
        for k, v in other.terms.items():
            out[k] = out.get(k, 0.0) + v
        return Point(out)

    def __sub__(self, other: Point) -> Point:
        return self + other * -1.0

    def __mul__(self, scale: float) -> Point:
        return Point({k: v * scale for k, v in self.terms.items()})

    __rmul__ = __mul__


@dataclass(frozen=True)
class RigidBody:
    """A rigid body with a translation and (optionally) a rotation DOF.

    A point at ``x`` moves ``t + (x - x_ref) * r`` (``t`` translation, m;
    ``r`` rotation, rad). ``inertia=None`` gives a translation-only body.
    With ``prescribed=True`` the coordinates are inputs, not DOFs.
    """

    name: str
    x_ref: float
    mass: float
    inertia: float | None = None
    translation: str = "z"
    rotation: str = "theta"
    prescribed: bool = False

    def coordinates(self) -> list[tuple[str, float]]:
        """``(name, generalised mass)`` of each coordinate."""
        out = [(f"{self.name}.{self.translation}", self.mass)]
        if self.inertia is not None:
            out.append((f"{self.name}.{self.rotation}", self.inertia))
        return out

    def point(self, x: float) -> Point:
        """The displacement of the body's point at ``x`` (m from the car body's front end)."""
        terms = {f"{self.name}.{self.translation}": 1.0}
        if self.inertia is not None:
            terms[f"{self.name}.{self.rotation}"] = x - self.x_ref
        return Point(terms)


@dataclass(frozen=True)
class FlexibleBeam:
    """The car body: a free-free uniform beam with rigid translation, rotation and modes.

    A point at ``x`` moves ``t + (x - L/2) r + sum_i Y_i(x) q_i`` (Eq. 14); each
    modal coordinate has generalised mass ``mass`` (errata 1), stiffness
    ``mass w_i^2`` and damping ``2 zeta_i w_i mass`` (Eq. 16).
    """

    name: str
    length: float
    mass: float
    inertia: float
    modes: tuple[ModeParams, ...] = ()
    translation: str = "z"
    rotation: str = "theta"

    @property
    def x_ref(self) -> float:
        """Reference point, the beam's centre ``L/2``, m."""
        return self.length / 2

    def mode_coordinate(self, mode: ModeParams) -> str:
        """Coordinate name of a modal coordinate."""
        return f"{self.name}.q_{mode.name}"

    def coordinates(self) -> list[tuple[str, float]]:
        """``(name, generalised mass)`` of each coordinate."""
        out = [
            (f"{self.name}.{self.translation}", self.mass),
            (f"{self.name}.{self.rotation}", self.inertia),
        ]
        return out + [(self.mode_coordinate(m), self.mass) for m in self.modes]

    def point(self, x: float) -> Point:
        """The displacement of the beam at ``x`` (m from the front end), Eq. 14."""
        terms = {
            f"{self.name}.{self.translation}": 1.0,
            f"{self.name}.{self.rotation}": x - self.x_ref,
        }
        for m in self.modes:
            terms[self.mode_coordinate(m)] = float(mode_shape(m.order, x, self.length))
        return Point(terms)

    def internal_elements(self) -> list[SpringDamper]:
        """The modal stiffness and damping of each flexible mode (grounded on ``q_i``)."""
        out = []
        for m in self.modes:
            w = 2 * np.pi * m.frequency_hz
            q = Point({self.mode_coordinate(m): 1.0})
            out.append(SpringDamper(q, None, self.mass * w**2, 2 * m.damping_ratio * w * self.mass))
        return out


@dataclass(frozen=True)
class SpringDamper:
    """A linear spring ``k`` (N/m) and viscous damper ``c`` (N s/m) between two points.

    ``b=None`` ties ``a`` to the ground. The force on ``a`` is ``-k (a - b) - c (a' - b')``.
    """

    a: Point
    b: Point | None
    k: float
    c: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class Inertia:
    """A mass (kg, or kg m^2 for a rotation row) rigidly following ``point`` (DOFs only)."""

    point: Point
    mass: float


@dataclass(frozen=True)
class ForceInput:
    """A named external force (N) acting along ``point``'s direction (positive with it)."""

    name: str
    point: Point


@dataclass(frozen=True)
class HertzContact:
    """Nonlinear wheel-rail contact (Eq. 9) linearised in the model about its preload.

    ``gap`` is the compression *deviation* from static equilibrium (wheelset minus
    track, m, positive = more compression); ``preload_n`` the static load of the
    wheelset (both wheels); ``g_const`` the Hertz constant ``G`` (m/N^(2/3)); the
    wheelset has ``wheels`` wheels sharing the load. ``force_name`` is the force
    input through which a simulator applies the nonlinear residual.
    """

    name: str
    gap: Point
    preload_n: float
    g_const: float
    force_name: str
    wheels: int = 2

    @property
    def static_compression_m(self) -> float:
        """Static compression of each wheel, ``G (P0/wheels)^(2/3)``, m."""
        return self.g_const * (self.preload_n / self.wheels) ** (2.0 / 3.0)

    @property
    def stiffness_n_per_m(self) -> float:
        """Tangent stiffness of the wheelset's contacts at the preload, N/m."""
        d0 = self.static_compression_m
        return self.wheels * 1.5 * np.sqrt(d0) / self.g_const**1.5

    def force(self, gap: np.ndarray) -> np.ndarray:
        """Total contact force (N, pushing the wheelset up) at compression deviation ``gap``.

        ``wheels * [(d0 + gap)/G]^(3/2)`` for positive compression, 0 on loss of contact.
        """
        d = np.maximum(self.static_compression_m + gap, 0.0)
        return self.wheels * (d / self.g_const) ** 1.5


@dataclass(frozen=True)
class LinearModel:
    """``M q'' + C q' + K q = Ku u + Cu u' + F f`` with named coordinates and points.

    Attributes
    ----------
    dofs, inputs, forces : tuple of str
        Names of the DOFs ``q``, prescribed displacements ``u`` and forces ``f``.
    M, C, K : numpy.ndarray
        ``(n, n)`` mass (kg), damping (N s/m) and stiffness (N/m) matrices.
    Ku, Cu : numpy.ndarray
        ``(n, p)`` stiffness and damping coupling to the prescribed inputs.
    F : numpy.ndarray
        ``(n, nf)`` force distribution.
    points : mapping of str to Point
        Named output points.
    contacts : tuple of HertzContact
        Nonlinear contacts that are linearised in ``K`` (for time simulation).
    """

    dofs: tuple[str, ...]
    inputs: tuple[str, ...]
    forces: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Ku: np.ndarray
    Cu: np.ndarray
    F: np.ndarray
    points: Mapping[str, Point] = field(default_factory=dict)
    contacts: tuple[HertzContact, ...] = ()

    @property
    def n_dofs(self) -> int:
        """Number of degrees of freedom."""
        return len(self.dofs)

    def rows(self, points: Sequence[str | Point]) -> tuple[np.ndarray, np.ndarray]:
        """Rows of ``points`` over the DOFs and the inputs: ``(Rq (k, n), Ru (k, p))``."""
        pts = [self.points[p] if isinstance(p, str) else p for p in points]
        return _rows(pts, self.dofs), _rows(pts, self.inputs)

    def input_vector(self, excitation: Mapping[str, complex]) -> tuple[np.ndarray, np.ndarray]:
        """``(u, f)`` vectors of an excitation mapping input/force names to amplitudes."""
        unknown = set(excitation) - set(self.inputs) - set(self.forces)
        if unknown:
            raise KeyError(
                f"unknown excitation name(s) {sorted(unknown)}; inputs are "
                f"{self.inputs}, forces are {self.forces}"
            )
        u = np.array([excitation.get(n, 0.0) for n in self.inputs], dtype=complex)
        f = np.array([excitation.get(n, 0.0) for n in self.forces], dtype=complex)
        return u, f

    def eigen(self) -> tuple[np.ndarray, np.ndarray]:
        """Damped modes: ``(frequencies_hz, damping_ratios)``, sorted by frequency.

        Frequencies are undamped natural frequencies ``|lambda| / (2 pi)`` of the
        complex poles ``lambda`` with positive imaginary part; damping ratios are
        ``-Re(lambda)/|lambda|``. Overdamped poles are left out.
        """
        lam = np.linalg.eigvals(state_matrix(self))
        lam = lam[lam.imag > 1e-9 * np.abs(lam)]
        order = np.argsort(np.abs(lam))
        lam = lam[order]
        return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


def dominant_modes(model: LinearModel, dofs: Sequence[str]) -> dict[str, tuple[float, float]]:
    """For each DOF, ``(frequency_hz, damping_ratio)`` of the mode it dominates most.

    The mode chosen for a DOF is the underdamped eigenmode in which that DOF has
    the largest share of the kinetic energy (``M_ii |phi_i|^2`` over the total),
    e.g. the coupled suspension mode of an equipment (its translation DOF) or a
    car-body flexible mode (its modal coordinate).
    """
    lam, vec = np.linalg.eig(state_matrix(model))
    keep = lam.imag > 1e-9 * np.abs(lam)
    lam, phi = lam[keep], vec[: model.n_dofs, keep]
    energy = np.abs(phi) ** 2 * np.diag(model.M)[:, None]
    share = energy / energy.sum(axis=0, keepdims=True)
    out = {}
    for d in dofs:
        k = int(np.argmax(share[model.dofs.index(d)]))
        out[d] = (float(np.abs(lam[k]) / (2 * np.pi)), float(-lam[k].real / np.abs(lam[k])))
    return out


def state_matrix(model: LinearModel) -> np.ndarray:
    """The ``(2n, 2n)`` first-order matrix ``A`` of ``x = [q, q']``, 1/s."""
    n = model.n_dofs
    minv_k = np.linalg.solve(model.M, model.K)
    minv_c = np.linalg.solve(model.M, model.C)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-minv_k, -minv_c]])


def _rows(points: Sequence[Point], names: Sequence[str]) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    out = np.zeros((len(points), len(names)))
    for r, p in enumerate(points):
        for k, v in p.terms.items():
            if k in index:
                out[r, index[k]] += v
    return out


def _coordinates(bodies: Iterable[RigidBody | FlexibleBeam]) -> tuple[list, list]:
    dofs: list[tuple[str, float]] = []
    inputs: list[str] = []
    for b in bodies:
        if getattr(b, "prescribed", False):
            inputs += [name for name, _ in b.coordinates()]
        else:
            dofs += b.coordinates()
    names = [n for n, _ in dofs] + inputs
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"duplicate coordinate name(s) {sorted(dup)}")
    return dofs, inputs


def assemble(
    bodies: Sequence[RigidBody | FlexibleBeam],
    elements: Sequence[SpringDamper],
    *,
    inertias: Sequence[Inertia] = (),
    forces: Sequence[ForceInput] = (),
    points: Mapping[str, Point] | None = None,
    contacts: Sequence[HertzContact] = (),
) -> LinearModel:
    """Assemble ``M, C, K, Ku, Cu, F`` from bodies, elements, inertias and forces.

    Flexible bodies contribute their modal stiffness and damping themselves.
    Every coordinate named by an element must belong to a body.
    """
    dof_list, inputs = _coordinates(bodies)
    dofs = tuple(n for n, _ in dof_list)
    known = set(dofs) | set(inputs)
    elements = list(elements) + [
        e for b in bodies if isinstance(b, FlexibleBeam) for e in b.internal_elements()
    ]
    M = np.diag([m for _, m in dof_list]).astype(float)
    K, C = np.zeros_like(M), np.zeros_like(M)
    Ku, Cu = np.zeros((len(dofs), len(inputs))), np.zeros((len(dofs), len(inputs)))
    for e in elements:
        d = e.a if e.b is None else e.a - e.b
        _check_known(d, known)
        rq, ru = _rows([d], dofs)[0], _rows([d], inputs)[0]
        K += e.k * np.outer(rq, rq)
        C += e.c * np.outer(rq, rq)
        Ku -= e.k * np.outer(rq, ru)
        Cu -= e.c * np.outer(rq, ru)
    for i in inertias:
        _check_known(i.point, set(dofs))
        r = _rows([i.point], dofs)[0]
        M += i.mass * np.outer(r, r)
    F = _rows([f.point for f in forces], dofs).T.reshape(len(dofs), len(forces))
    return LinearModel(
        dofs=dofs,
        inputs=tuple(inputs),
        forces=tuple(f.name for f in forces),
        M=M,
        C=C,
        K=K,
        Ku=Ku,
        Cu=Cu,
        F=F,
        points=MappingProxyType(dict(points or {})),
        contacts=tuple(contacts),
    )


def _check_known(p: Point, known: set[str]) -> None:
    unknown = set(p.terms) - known
    if unknown:
        raise ValueError(f"point refers to unknown coordinate(s) {sorted(unknown)}")
