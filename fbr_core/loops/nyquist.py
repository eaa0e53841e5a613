"""Closed-loop stability by the argument principle: the plant's frequency response once, each tuning in milliseconds.

A map of a controller's tuning (a PI's (Kp, Ti), ...) on a fine plant asks
the same question many times about one plant: does the linearised loop have
an eigenvalue in the unstable region?  The dense eigenproblem answers it in
seconds per point on an 800-state plant (a sampled loop also needs the
exponential of the joint matrix).  Here the plant's part is computed once.

With the plant linearised at the operating point (x' = A x + B F, the
measurements m = C x) and a controller whose linearisation is
xc' = g_c xc + g_m m + g_F F, F = F_c xc + F_m m (the partial derivatives of
:class:`ControllerPartials`), the block determinant and the matrix
determinant lemma give, exactly,

    det(sI - A_cl) = det(sI - A) det(sI - A_c) f(s),
    f(s) = 1 - k(s) P(s),   P(s) = C (sI - A)^-1 B,
    A_c = g_c + g_F F_c,    k(s) = F_m + F_c (sI - A_c)^-1 (g_m + g_F F_m).

A sampled loop (F and m held over each period Ts, as the simulation does)
has the same form in z with A -> exp(A Ts), B -> int_0^Ts exp(A t) dt B and
the controller's exponential likewise.  The number of closed-loop
eigenvalues in the unstable region U is then

    Z = #eig(A) in U + #eig(A_c) in U - W,

W the counter-clockwise winding number of f around 0 along the boundary of
U: the line Re s = -1e-9 1/h (continuous; the dense verdict's threshold) or
the circle |z| = 1 - 1e-9 (sampled).  f(conj s) = conj f(s), so half the
boundary is evaluated; P on it is computed once per plant from a triangular
form of A (or of exp(A Ts)): an upwind plant is block lower triangular in
node-major order, and a unitary change of basis inside each node's block
makes it triangular at a cost linear in the state count; any other plant
gets a complex Schur form.  Each point of the boundary is then one
triangular solve.  The boundary's grid is refined until f's phase moves by
less than a quarter turn between neighbours for the tuning asked about; a
tuning the grid cannot resolve raises :class:`Unresolved` (the caller falls
back to the eigenproblem).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from fbr_core.control.base import updates_at_samples

__all__ = ["ControllerPartials", "controller_partials", "PlantResponse", "plant_response", "unstable_count",
           "Unresolved", "MARGIN"]

#: distance of the boundary inside the stable region: Re s = -MARGIN (1/h), |z| = 1 - MARGIN
MARGIN = 1e-9

_MAX_STEP = np.pi / 4  # largest phase step of f between neighbouring boundary points, rad
_MAX_REFINE = 12  # rounds of refinement before a tuning is called unresolved
_MAX_POINTS = 200_000  # boundary points at most (a plant whose response needs more is unresolved)


class Unresolved(ArithmeticError):
    """The boundary grid could not resolve f's phase for this tuning (decide with the eigenproblem instead)."""


@dataclass(frozen=True)
class ControllerPartials:
    """A controller linearised at an operating point (central differences of ``law`` and ``derivative``).

    With nc controller states and nm measurements: ``F_c`` (nc,) and
    ``F_m`` (nm,) are dF/dxc and dF/dm (m^3/h per state unit, per g/l);
    ``g_c`` (nc, nc), ``g_m`` (nc, nm), ``g_F`` (nc,) are d xc'/d xc,
    d xc'/d m and d xc'/d F (the applied and the asked flow moved together);
    ``u_c``, ``u_m``, ``u_F`` the same of a discrete-time controller's
    update at a sample, xc+ = update(xc, m, F) (None: the update keeps xc).
    """

    F_c: np.ndarray
    F_m: np.ndarray
    g_c: np.ndarray
    g_m: np.ndarray
    g_F: np.ndarray
    u_c: np.ndarray | None = None
    u_m: np.ndarray | None = None
    u_F: np.ndarray | None = None


def _fd(fun, v, h_rel=1e-6):
    v = np.asarray(v, float)
    f0 = np.atleast_1d(np.asarray(fun(v), float))
    J = np.empty((f0.size, v.size))
    for j in range(v.size):
        h = h_rel * max(1.0, abs(v[j]))
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        J[:, j] = (np.atleast_1d(fun(vp)) - np.atleast_1d(fun(vm))) / (2 * h)
    return J


def controller_partials(controller, xc_op, m_op, r: float, F_op: float) -> ControllerPartials:
    """The partial derivatives of ``controller`` (the contract of :mod:`fbr_core.control.base`) at t = 0.

    ``xc_op`` its states in equilibrium, ``m_op`` the measurements (g/l),
    ``r`` the setpoint (g/l), ``F_op`` the flow (m^3/h) at the operating point.
    """
    xc_op, m_op = np.asarray(xc_op, float), np.asarray(m_op, float)
    update = {}
    if updates_at_samples(controller):
        update = dict(u_c=_fd(lambda v: controller.update(0.0, v, m_op, r, F_op), xc_op),
                      u_m=_fd(lambda v: controller.update(0.0, xc_op, v, r, F_op), m_op),
                      u_F=_fd(lambda v: controller.update(0.0, xc_op, m_op, r, v[0]), np.array([F_op]))[:, 0])
    return ControllerPartials(
        **update,
        F_c=_fd(lambda v: controller.law(0.0, v, m_op, r), xc_op)[0],
        F_m=_fd(lambda v: controller.law(0.0, xc_op, v, r), m_op)[0],
        g_c=_fd(lambda v: controller.derivative(0.0, v, m_op, r, F_op, F_op), xc_op),
        g_m=_fd(lambda v: controller.derivative(0.0, xc_op, v, r, F_op, F_op), m_op),
        g_F=_fd(lambda v: controller.derivative(0.0, xc_op, m_op, r, v[0], v[0]), np.array([F_op]))[:, 0],
    )


@dataclass
class PlantResponse:
    """P = C (sI - A)^-1 B on the boundary of the unstable region (continuous) or its z analogue (sampled).

    Attributes
    ----------
    Ts : float
        Sampling period, h (0: continuous).
    eigenvalues : ndarray complex
        Of A (1/h) or of exp(A Ts) (multipliers).
    grid : ndarray
        The boundary's parameter, increasing: the frequency omega (rad/h) on
        s = -MARGIN + j omega, or the angle theta (rad) on z = (1 - MARGIN) e^(j theta).
    values : ndarray complex (len(grid), nm)
        P at the grid's points (per m^3/h: g/l of each measurement).
    """

    Ts: float
    eigenvalues: np.ndarray
    grid: np.ndarray
    values: np.ndarray
    _T: np.ndarray = field(repr=False)
    _b: np.ndarray = field(repr=False)
    _c: np.ndarray = field(repr=False)
    _lower: bool = field(repr=False)

    @property
    def sampled(self) -> bool:
        return self.Ts > 0

    def point(self, w) -> np.ndarray:
        """The boundary's points s (1/h) or z at parameters ``w``."""
        w = np.asarray(w, float)
        return (1.0 - MARGIN) * np.exp(1j * w) if self.sampled else -MARGIN + 1j * w

    def unstable(self, eigenvalues) -> int:
        """How many of ``eigenvalues`` lie in the unstable region (beyond the boundary)."""
        ev = np.asarray(eigenvalues)
        return int(np.count_nonzero(np.abs(ev) > 1.0 - MARGIN if self.sampled else ev.real > -MARGIN))

    def evaluate(self, w) -> np.ndarray:
        """P at parameters ``w`` (one triangular solve each), shape (len(w), nm)."""
        Tf, diag = self._T, -np.diag(self._T).copy()
        idx = np.arange(diag.size)
        X = np.empty((diag.size, len(w)), complex, order="F")
        try:
            for k, z in enumerate(self.point(w)):
                Tf[idx, idx] = z - diag
                X[:, k] = sla.solve_triangular(Tf, self._b, lower=self._lower, check_finite=False)
        finally:
            Tf[idx, idx] = -diag
        return (self._c @ X).T

    def refine(self, w_new) -> None:
        """Add the points ``w_new`` to the grid (kept sorted)."""
        w_new = np.setdiff1d(np.asarray(w_new, float), self.grid)
        if w_new.size == 0:
            return
        grid = np.concatenate([self.grid, w_new])
        order = np.argsort(grid, kind="stable")
        self.grid = grid[order]
        self.values = np.concatenate([self.values, self.evaluate(w_new)])[order]


def _block_triangular_form(M: np.ndarray, order: np.ndarray, nb: int):
    """(T, U) with U^H M[order][:, order] U = T lower triangular, U block diagonal unitary; None if M is not
    block lower triangular in ``order`` with blocks of ``nb``."""
    Mn = M[np.ix_(order, order)]
    blk = np.arange(M.shape[0]) // nb
    above = blk[:, None] < blk[None, :]
    if np.max(np.abs(Mn[above]), initial=0.0) > 1e-13 * max(np.max(np.abs(Mn)), 1e-300):
        return None
    Mn[above] = 0.0
    blocks = []
    for i in range(0, Mn.shape[0], nb):
        _, Z = sla.schur(Mn[i:i + nb, i:i + nb].conj().T, output="complex")  # Z^H B Z = R^H: lower triangular
        blocks.append(Z)
    U = sp.block_diag(blocks, format="csr")
    T = np.asarray((U.conj().T @ (U.T @ Mn.T).T), complex)
    return np.tril(T), U


def _triangular(M: np.ndarray, order: np.ndarray, nb: int):
    """(T Fortran-ordered with its negation's off-diagonal, lower, to_basis, from_basis) for M = V T V^H."""
    found = _block_triangular_form(M, order, nb)
    if found is not None:
        T, U = found
        Uh = U.conj().T
        return T, True, lambda b: Uh @ b[order], lambda C: (U.T @ C[:, order].T).T
    T, Q = sla.schur(M, output="complex")
    return T, False, lambda b: Q.conj().T @ b, lambda C: C @ Q


def _initial_grid(ev: np.ndarray, Ts: float) -> np.ndarray:
    if Ts > 0:
        return np.unique(np.concatenate([[0.0], np.geomspace(1e-13, np.pi, 1400), np.linspace(0, np.pi, 1500)]))
    top = 10.0 * max(1.0, float(np.max(np.abs(ev), initial=1.0)))
    return np.unique(np.concatenate([[0.0], np.geomspace(1e-12, top, 100 * int(np.log10(top) + 13)),
                                     np.linspace(0, min(top, 40.0), 2000)]))


def plant_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, Ts: float = 0.0, order=None,
                   block: int = 1) -> PlantResponse:
    """The plant's part of the argument principle, computed once.

    Parameters
    ----------
    A : ndarray (n, n)
        d x'/d x at the operating point, 1/h (dense).
    B : ndarray (n,)
        d x'/d F, g/l/h per m^3/h.
    C : ndarray (nm, n)
        d m/d x (the sensor).
    Ts : float
        Sampling period, h (0: continuous).
    order : ndarray of int or None
        A permutation of the states in which A may be block lower triangular
        (the node-major order of an upwind plant); None: the identity.
    block : int
        The size of those diagonal blocks (the components per node).
    """
    A, B, C = np.asarray(A, float), np.asarray(B, float), np.asarray(C, float)
    n = A.shape[0]
    order = np.arange(n) if order is None else np.asarray(order)
    if Ts > 0:
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n] = A, B
        E = sla.expm(aug * Ts)
        M, b = E[:n, :n], E[:n, n]
    else:
        M, b = A, B
    T, lower, to_basis, from_basis = _triangular(M, order, block)
    ev = np.diag(T).copy()
    resp = PlantResponse(float(Ts), ev, np.empty(0), np.empty((0, C.shape[0]), complex),
                         np.asfortranarray(-T), to_basis(b.astype(complex)), from_basis(C.astype(complex)), lower)
    resp.refine(_initial_grid(ev, Ts))
    return resp


def _controller_loop(part: ControllerPartials, Ts: float):
    """(A_c, input matrix of k's dynamic part) of the controller, continuous or over one held period.

    Sampled: xc_{k+1} = Phi xc+ + Gam (g_m m_k + g_F F_k), xc+ = u_c xc_k + u_m m_k + u_F F_k at the sample,
    F_k = F_c xc_k + F_m m_k.
    """
    nc = part.g_c.shape[0]
    if Ts == 0 or nc == 0:
        return part.g_c + np.outer(part.g_F, part.F_c), part.g_m + np.outer(part.g_F, part.F_m)
    aug = np.zeros((2 * nc, 2 * nc))
    aug[:nc, :nc], aug[:nc, nc:] = part.g_c, np.eye(nc)
    E = sla.expm(aug * Ts)
    Phi, Gam = E[:nc, :nc], E[:nc, nc:]
    if part.u_c is None:
        xc, m, F = Phi, Gam @ part.g_m, Gam @ part.g_F
    else:
        xc, m, F = Phi @ part.u_c, Phi @ part.u_m + Gam @ part.g_m, Phi @ part.u_F + Gam @ part.g_F
    return xc + np.outer(F, part.F_c), m + np.outer(F, part.F_m)


def _f(resp: PlantResponse, part: ControllerPartials, Ac: np.ndarray, inp: np.ndarray) -> np.ndarray:
    """f = 1 - k P at the grid's points."""
    k = np.broadcast_to(part.F_m, resp.values.shape).astype(complex)
    if Ac.shape[0]:
        # near z = 1 (a PI's integrator) z - 1 keeps a relative error of 1e-7: |z - 1| >= MARGIN = 1e-9
        mats = resp.point(resp.grid)[:, None, None] * np.eye(Ac.shape[0]) - Ac
        rhs = np.broadcast_to(inp, mats.shape[:1] + inp.shape)
        k = k + np.einsum("c,kcm->km", part.F_c, np.linalg.solve(mats, rhs))
    return 1.0 - np.sum(k * resp.values, axis=1)


def unstable_count(resp: PlantResponse, part: ControllerPartials) -> int:
    """The number of closed-loop eigenvalues (multipliers) in the unstable region for the controller ``part``.

    Refines ``resp``'s grid where this tuning needs it; raises
    :class:`Unresolved` when it cannot (f vanishing on the boundary, or the
    phase still jumping after the refinements).
    """
    Ac, inp = _controller_loop(part, resp.Ts)
    for _ in range(_MAX_REFINE):
        f = _f(resp, part, Ac, inp)
        if not np.all(np.isfinite(f)) or np.min(np.abs(f)) < 1e-12:
            raise Unresolved("f vanishes on the boundary: a closed-loop eigenvalue sits on it")
        steps = np.angle(f[1:] / f[:-1])
        coarse = np.nonzero(np.abs(steps) > _MAX_STEP)[0]
        tail_ok = resp.sampled or abs(f[-1] - 1.0) < 0.5
        if coarse.size == 0 and tail_ok:
            break
        if resp.grid.size + 3 * coarse.size > _MAX_POINTS:
            raise Unresolved(f"the boundary needs more than {_MAX_POINTS} points for this tuning")
        g = resp.grid
        new = [g[coarse] + (g[coarse + 1] - g[coarse]) * q for q in (0.25, 0.5, 0.75)]
        if not tail_ok:
            new.append(g[-1] * np.geomspace(1.5, 100.0, 12))
        resp.refine(np.concatenate(new))
    else:
        raise Unresolved(f"f's phase is not resolved after {_MAX_REFINE} refinements")
    turns = 2.0 * (np.sum(steps) - (0.0 if resp.sampled else np.angle(f[-1]))) / (2 * np.pi)
    winding = int(round(turns))
    if abs(turns - winding) > 1e-3:
        raise Unresolved(f"the winding number is not an integer ({turns:.4f})")
    count = resp.unstable(resp.eigenvalues) + resp.unstable(np.linalg.eigvals(Ac) if Ac.size else []) - winding
    if count < 0:
        raise Unresolved(f"a negative count of unstable eigenvalues ({count})")
    return count
