"""Lumped rotational components and a drive controller, named after the Modelica Standard Library.

Mechanical parts follow Modelica.Mechanics.Rotational (Inertia, Spring, Damper, SpringDamper,
IdealGear, Torque, Fixed): each has parameters, flanges carrying an angle phi [rad] and a cut
torque tau [N m], and the same linear equations as its Modelica counterpart. Flanges are
joined with :func:`connect` (Modelica's ``connect``: equal angles, torques summing to zero),
and a :class:`RotationalNetwork` assembles the connected parts into the linear second-order
system M z'' + D z' + K z = B u over independent coordinates z, and from it a python-control
state-space model with named states, inputs and outputs.

The controller parts follow Modelica.Blocks (Gain, PI, Feedback, Add) and are python-control
state-space systems with named signals; :class:`CascadeController` wires them into a drive's
cascade: position P, velocity PI, velocity and torque feedforward.

    q_ref ->(+)- kp ->(+)-> w_ref ->(+)- PI(kv, Ti) ->(+)-> tau
             ^-q_meas   ^ v_ff        ^-w_meas          ^ tau_ff
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "ModelError",
    "Flange",
    "Inertia",
    "Spring",
    "Damper",
    "SpringDamper",
    "IdealGear",
    "Torque",
    "Fixed",
    "connect",
    "RotationalNetwork",
    "SecondOrderSystem",
    "Gain",
    "PI",
    "Feedback",
    "Add",
    "CascadeController",
]


class ModelError(ZtsError, ValueError):
    """A component parameter or a connection of components is invalid."""


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ModelError(f"{name} must be finite and {bound}, got {value!r}")
    return v


@dataclass(eq=False)
class Flange:
    """A rotational flange (Modelica.Mechanics.Rotational.Interfaces.Flange).

    Carries the absolute angle phi [rad] and the cut torque tau [N m]; it belongs to one
    component and is joined to other flanges with :func:`connect`.
    """

    owner: Any  # the component it belongs to (anything with a name)
    name: str
    links: list[Flange] = field(default_factory=list, repr=False)

    @property
    def path(self) -> str:
        return f"{self.owner.name}.{self.name}"


def connect(a: Flange, b: Flange) -> None:
    """Join two flanges: equal angles, cut torques summing to zero (Modelica ``connect``)."""
    if not isinstance(a, Flange) or not isinstance(b, Flange):
        raise ModelError(f"connect() joins two flanges, got {a!r} and {b!r}")
    if a is b:
        raise ModelError(f"cannot connect flange {a.path} to itself")
    a.links.append(b)
    b.links.append(a)


class _Component:
    name: str

    def flanges(self) -> tuple[Flange, ...]:
        return tuple(v for v in vars(self).values() if isinstance(v, Flange))


class Inertia(_Component):
    """Rotational inertia (Modelica.Mechanics.Rotational.Components.Inertia).

    Equations: phi = flange_a.phi = flange_b.phi, w = der(phi), J der(w) =
    flange_a.tau + flange_b.tau. States phi [rad], w [rad/s].

    Parameters
    ----------
    name : str
    J : float > 0, moment of inertia [kg m^2]
    """

    def __init__(self, name: str, J: float) -> None:
        self.name = name
        self.J = _positive(f"{name}.J", J)
        self.flange_a = Flange(self, "flange_a")
        self.flange_b = Flange(self, "flange_b")


class SpringDamper(_Component):
    """Linear spring and damper in parallel (Modelica ...Components.SpringDamper).

    Equations: phi_rel = flange_b.phi - flange_a.phi, tau = c (phi_rel - phi_rel0) +
    d der(phi_rel), flange_b.tau = tau, flange_a.tau = -tau.

    Parameters
    ----------
    name : str
    c : float >= 0, spring constant [N m/rad]
    d : float >= 0, damping constant [N m s/rad]
    """

    def __init__(self, name: str, c: float, d: float) -> None:
        self.name = name
        self.c = _positive(f"{name}.c", c, allow_zero=True)
        self.d = _positive(f"{name}.d", d, allow_zero=True)
        self.flange_a = Flange(self, "flange_a")
        self.flange_b = Flange(self, "flange_b")


class Spring(SpringDamper):
    """Linear spring (Modelica ...Components.Spring): SpringDamper with d = 0.

    Parameters
    ----------
    name : str
    c : float > 0, spring constant [N m/rad]
    """

    def __init__(self, name: str, c: float) -> None:
        super().__init__(name, _positive(f"{name}.c", c), 0.0)


class Damper(SpringDamper):
    """Linear damper (Modelica ...Components.Damper): SpringDamper with c = 0.

    Parameters
    ----------
    name : str
    d : float > 0, damping constant [N m s/rad]
    """

    def __init__(self, name: str, d: float) -> None:
        super().__init__(name, 0.0, _positive(f"{name}.d", d))


class IdealGear(_Component):
    """Ideal lossless gear (Modelica ...Components.IdealGear), support fixed.

    Equations: flange_a.phi = ratio flange_b.phi, 0 = ratio flange_a.tau + flange_b.tau.

    Parameters
    ----------
    name : str
    ratio : float != 0, transmission ratio flange_a.phi / flange_b.phi [1]
    """

    def __init__(self, name: str, ratio: float) -> None:
        self.name = name
        r = float(ratio)
        if not math.isfinite(r) or r == 0:
            raise ModelError(f"{name}.ratio must be finite and non-zero, got {ratio!r}")
        self.ratio = r
        self.flange_a = Flange(self, "flange_a")
        self.flange_b = Flange(self, "flange_b")


class Torque(_Component):
    """Torque source with fixed support (Modelica.Mechanics.Rotational.Sources.Torque).

    Equation: flange.tau = -tau, with tau [N m] an input signal named ``name``.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.flange = Flange(self, "flange")


class Fixed(_Component):
    """Flange fixed in the housing (Modelica ...Components.Fixed): flange.phi = phi0 = 0."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.flange = Flange(self, "flange")


@dataclass(frozen=True)
class SecondOrderSystem:
    """M z'' + D z' + K z = B u over independent coordinates z (angles [rad]).

    coords : names of the coordinates (the inertia, or flange, each one is the angle of)
    inputs : names of the torque inputs [N m]
    T : (n_flange_sets, n_coords), the angle of every connection set as T z
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    T: np.ndarray
    coords: tuple[str, ...]
    inputs: tuple[str, ...]


class RotationalNetwork:
    """Connected rotational components, assembled into a linear model.

    Parameters
    ----------
    components : sequence of components, every flange connected or a free end

    Notes
    -----
    Connected flanges form connection sets, each with one angle. Rigid parts (an Inertia's
    two flanges) share a set. Gear and Fixed equations are linear constraints G phi = 0
    on the set angles; they are eliminated by Gaussian elimination that prefers massless
    sets as the dependent ones, so the remaining coordinates are inertia angles with a
    physical meaning (a general null-space basis would mix them). Every remaining
    coordinate must carry inertia: a massless coordinate would make M singular.
    """

    def __init__(self, components: Iterable[_Component]) -> None:
        self.components = list(components)
        names = [c.name for c in self.components]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"component names must be unique, repeated: {dup}")
        flanges = [f for c in self.components for f in c.flanges()]
        known = set(map(id, flanges))
        for f in flanges:
            for g in f.links:
                if id(g) not in known:
                    raise ModelError(
                        f"flange {f.path} is connected to {g.path}, whose component is "
                        "not in this network"
                    )
        # Union-find over flanges: a connection set shares one angle.
        parent = {id(f): id(f) for f in flanges}

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        def union(a: Flange, b: Flange) -> None:
            parent[find(id(a))] = find(id(b))

        for f in flanges:
            for g in f.links:
                union(f, g)
        for c in self.components:
            if isinstance(c, Inertia):
                union(c.flange_a, c.flange_b)
        roots = []
        for f in flanges:
            r = find(id(f))
            if r not in roots:
                roots.append(r)
        self._set_of = {id(f): roots.index(find(id(f))) for f in flanges}
        self._flanges = flanges
        self._n_sets = len(roots)

    def set_index(self, flange: Flange) -> int:
        """Index of the connection set a flange belongs to."""
        try:
            return self._set_of[id(flange)]
        except KeyError:
            raise ModelError(f"flange {flange.path} is not part of this network") from None

    def assemble(self) -> SecondOrderSystem:
        """Assemble M, D, K, B over independent coordinates (see the class notes)."""
        n = self._n_sets
        mass = np.zeros((n, n))
        damp = np.zeros((n, n))
        stiff = np.zeros((n, n))
        torques = [c for c in self.components if isinstance(c, Torque)]
        bu = np.zeros((n, len(torques)))
        constraints = []
        set_name: list[str | None] = [None] * n
        for c in self.components:
            if isinstance(c, Inertia):
                i = self.set_index(c.flange_a)
                mass[i, i] += c.J
                set_name[i] = set_name[i] or c.name
            elif isinstance(c, SpringDamper):
                a, b = self.set_index(c.flange_a), self.set_index(c.flange_b)
                # potential 0.5 c (phi_b - phi_a)^2 and dissipation 0.5 d (w_b - w_a)^2
                for mat, val in ((stiff, c.c), (damp, c.d)):
                    mat[a, a] += val
                    mat[b, b] += val
                    mat[a, b] -= val
                    mat[b, a] -= val
            elif isinstance(c, IdealGear):
                row = np.zeros(n)
                row[self.set_index(c.flange_a)] += 1.0
                row[self.set_index(c.flange_b)] -= c.ratio
                constraints.append((c.name, row))
            elif isinstance(c, Fixed):
                row = np.zeros(n)
                row[self.set_index(c.flange)] = 1.0
                constraints.append((c.name, row))
            elif isinstance(c, Torque):
                bu[self.set_index(c.flange), torques.index(c)] += 1.0
            else:
                raise ModelError(f"unknown component type {type(c).__name__} ({c.name})")
        for i in range(n):
            if set_name[i] is None:
                f = next(f for f in self._flanges if self._set_of[id(f)] == i)
                set_name[i] = f.path
        transform, free = self._eliminate(constraints, np.diag(mass) > 0)
        if not free:
            raise ModelError("the network has no free coordinate: everything is fixed")
        m_r = transform.T @ mass @ transform
        # a coordinate is named after the connection set it is the angle of
        coord_names = [set_name[j] for j in free]
        diag = np.diag(m_r)
        bad = [coord_names[j] for j in range(len(diag)) if not diag[j] > 0]
        if bad:
            raise ModelError(
                f"coordinates without inertia {bad}: attach an Inertia or fix them "
                "(a massless coordinate makes the mass matrix singular)"
            )
        return SecondOrderSystem(
            M=m_r,
            D=transform.T @ damp @ transform,
            K=transform.T @ stiff @ transform,
            B=transform.T @ bu,
            T=transform,
            coords=tuple(name or "" for name in coord_names),  # every free set has a mass
            inputs=tuple(t.name for t in torques),
        )

    def _eliminate(
        self, constraints: list[tuple[str, np.ndarray]], has_mass: np.ndarray
    ) -> tuple[np.ndarray, list[int]]:
        # Hand-written: scipy's null_space returns an orthonormal basis that mixes angles;
        # elimination keeps unit columns, so each coordinate is one connection set's angle.
        n = self._n_sets
        rows = [r.copy() for _, r in constraints]
        names = [nm for nm, _ in constraints]
        pivots: list[int] = []
        reduced: list[np.ndarray] = []
        for nm, row in zip(names, rows, strict=True):
            for p, prow in zip(pivots, reduced, strict=True):
                row = row - row[p] * prow
            cand = np.flatnonzero(np.abs(row) > 1e-12)
            if cand.size == 0:
                raise ModelError(f"constraint of {nm} is redundant or contradicts another")
            # prefer a massless set as the dependent one
            massless = [j for j in cand if not has_mass[j]]
            p = int(massless[0]) if massless else int(cand[0])
            row = row / row[p]
            reduced = [r - r[p] * row for r in reduced]
            pivots.append(p)
            reduced.append(row)
        free = [j for j in range(n) if j not in pivots]
        transform = np.zeros((n, len(free)))
        for k, j in enumerate(free):
            transform[j, k] = 1.0
            for p, prow in zip(pivots, reduced, strict=True):
                transform[p, k] = -prow[j]
        return transform, free

    def state_space(
        self, outputs: dict[str, tuple[Flange, str]], name: str = "mech"
    ) -> ct.StateSpace:
        """The network as a python-control state-space system.

        Parameters
        ----------
        outputs : {signal name: (flange, "phi" | "w")}, angle [rad] or speed [rad/s]
        name : str, the system's name

        Returns
        -------
        control.StateSpace
            States ``<coord>_phi`` and ``<coord>_w``; inputs the Torque sources' names [N m].
        """
        import control as ct

        sec = self.assemble()
        nz = len(sec.coords)
        minv = np.linalg.inv(sec.M)
        a = np.block([[np.zeros((nz, nz)), np.eye(nz)], [-minv @ sec.K, -minv @ sec.D]])
        b = np.vstack([np.zeros((nz, sec.B.shape[1])), minv @ sec.B])
        c = np.zeros((len(outputs), 2 * nz))
        for k, (flange, what) in enumerate(outputs.values()):
            row = sec.T[self.set_index(flange)]
            if what == "phi":
                c[k, :nz] = row
            elif what == "w":
                c[k, nz:] = row
            else:
                raise ModelError(f"output of {flange.path} must be 'phi' or 'w', got {what!r}")
        states = [f"{q}_phi" for q in sec.coords] + [f"{q}_w" for q in sec.coords]
        return ct.ss(
            a,
            b,
            c,
            np.zeros((len(outputs), b.shape[1])),
            inputs=list(sec.inputs),
            outputs=list(outputs),
            states=states,
            name=name,
        )


# --- Modelica.Blocks-like parts, as python-control systems with named signals -------------


def Gain(name: str, k: float, u: str, y: str) -> ct.StateSpace:  # noqa: N802 - Modelica block name
    """y = k u (Modelica.Blocks.Math.Gain)."""
    import control as ct

    kk = float(k)
    if not math.isfinite(kk):
        raise ModelError(f"{name}.k must be finite, got {k!r}")
    return ct.ss([], [], [], [[kk]], inputs=[u], outputs=[y], name=name)


def PI(name: str, k: float, T: float, u: str, y: str) -> ct.StateSpace:  # noqa: N802 - Modelica block name
    """y = k (u + x / T), der(x) = u (Modelica.Blocks.Continuous.PI).

    Parameters
    ----------
    k : float > 0, gain [output unit / input unit]
    T : float > 0, integral time [s]
    """
    import control as ct

    kk = _positive(f"{name}.k", k)
    tt = _positive(f"{name}.T", T)
    return ct.ss(
        [[0.0]], [[1.0]], [[kk / tt]], [[kk]], inputs=[u], outputs=[y], states=["x"], name=name
    )


def Feedback(name: str, u1: str, u2: str, y: str) -> ct.StateSpace:  # noqa: N802 - Modelica block name
    """y = u1 - u2 (Modelica.Blocks.Math.Feedback)."""
    import control as ct

    return ct.summing_junction(inputs=[u1, "-" + u2], output=y, name=name)


def Add(name: str, u1: str, u2: str, y: str) -> ct.StateSpace:  # noqa: N802 - Modelica block name
    """y = u1 + u2 (Modelica.Blocks.Math.Add)."""
    import control as ct

    return ct.summing_junction(inputs=[u1, u2], output=y, name=name)


class CascadeController:
    """A servo drive's cascade: position P, velocity PI, velocity and torque feedforward.

    w_ref = kp (q_ref - q_meas) + v_ff;  tau = kv (e + x / Ti) + tau_ff, der(x) = e,
    e = w_ref - w_meas.

    Parameters
    ----------
    name : str
    kp : float > 0, position gain [1/s]
    kv : float > 0, velocity gain [N m s/rad]
    Ti : float > 0, velocity-loop integral time [s]
    """

    def __init__(self, name: str, kp: float, kv: float, Ti: float) -> None:
        self.name = name
        self.kp = _positive(f"{name}.kp", kp)
        self.kv = _positive(f"{name}.kv", kv)
        self.Ti = _positive(f"{name}.Ti", Ti)

    def parts(self, prefix: str = "", torque_feedforward: bool = True) -> list[ct.StateSpace]:
        """The Blocks-like parts with signal names prefixed by ``prefix``.

        Without ``torque_feedforward`` the PI output is ``tau`` and there is no tau_ff input.
        """
        p = prefix
        n = self.name
        if not torque_feedforward:
            return [
                Feedback(f"{n}_pos_err", p + "q_ref", p + "q_meas", p + "e_q"),
                Gain(f"{n}_kp", self.kp, p + "e_q", p + "w_p"),
                Add(f"{n}_vff", p + "w_p", p + "v_ff", p + "w_ref"),
                Feedback(f"{n}_vel_err", p + "w_ref", p + "w_meas", p + "e_w"),
                PI(f"{n}_pi", self.kv, self.Ti, p + "e_w", p + "tau"),
            ]
        return [
            Feedback(f"{n}_pos_err", p + "q_ref", p + "q_meas", p + "e_q"),
            Gain(f"{n}_kp", self.kp, p + "e_q", p + "w_p"),
            Add(f"{n}_vff", p + "w_p", p + "v_ff", p + "w_ref"),
            Feedback(f"{n}_vel_err", p + "w_ref", p + "w_meas", p + "e_w"),
            PI(f"{n}_pi", self.kv, self.Ti, p + "e_w", p + "tau_pi"),
            Add(f"{n}_tff", p + "tau_pi", p + "tau_ff", p + "tau"),
        ]

    def state_space(self) -> ct.StateSpace:
        """The controller alone: inputs q_ref, v_ff, tau_ff, q_meas, w_meas; output tau."""
        import control as ct

        return ct.interconnect(
            self.parts(),
            inputs=["q_ref", "v_ff", "tau_ff", "q_meas", "w_meas"],
            outputs=["tau"],
            name=self.name,
        )
