"""The compiled plant and its Radau IIA integrator, as plain Python that :mod:`fbr_core.compiled.codegen` compiles.

This module is the text of the kernel, not a module to call: the generated
module of a network (:func:`fbr_core.compiled.codegen.kernel_module`) is its
kinetics, ``node_sources(x, p, K, s)`` and ``node_jacobian(x, p, K, Jb)``,
followed by this text, and numba compiles the whole with ``cache=True``.
Every function here is what :class:`fbr_core.system.DiscreteSystem` and
:class:`fbr_core.solvers.radau.BandedRadau` compute, in the same order of
operations, on arrays instead of Python objects:

* ``plant_rhs``: ``rhs_node_major`` (the kinetics at each node, then each
  group of the linear transport, ``scale (sum_k d_k xi2 + d0 xi2_in)``);
* ``plant_jacobian``: ``jacobian_banded`` (LAPACK band storage, transposed: a column is contiguous);
* ``band_lu`` / ``band_solve``: LAPACK's unblocked ``?gbtf2`` / ``?gbtrs``
  (partial pivoting on |re| + |im|, as ``izamax``), real and complex;
* ``radau_segment``: ``BandedRadau.restart`` then ``step`` until the end of
  a held interval, writing the dense output at the requested times.

The plant tuple ``P`` is :meth:`fbr_core.compiled.plant.CompiledPlant.plant`:
``(n1, n2, M, ml, mu, bk, bg, boff, bdata, d0, flow_group, A, p, K)``.
"""

import math

import numpy as np

S6 = 6 ** 0.5
RC = np.array([(4 - S6) / 10, (4 + S6) / 10, 1.0])
RE = np.array([-13 - 7 * S6, -13 + 7 * S6, -1]) / 3
MU_REAL = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
MU_COMPLEX = 3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)) - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6))
RT = np.array([[0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
               [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
               [1.0, 1.0, 0.0]])
RTI = np.array([[4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
                [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
                [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
RP = np.array([[13 / 3 + 7 * S6 / 3, -23 / 3 - 22 * S6 / 3, 10 / 3 + 5 * S6],
               [13 / 3 - 7 * S6 / 3, -23 / 3 + 22 * S6 / 3, 10 / 3 - 5 * S6],
               [1 / 3, -8 / 3, 10 / 3]])
NEWTON_MAXITER = 6
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = 2.220446049250313e-16

# status codes of radau_segment
DONE, MORE, TOO_SMALL, NOT_FINITE, SINGULAR = 0, 1, 2, 3, 4


def plant_rhs(t, y, out, P, F, s0, s1, ta):
    """d y/dt of the node-major plant at flow F (m^3/h), inlet ``s0 + s1 (t - ta)`` (g/l); written into ``out``."""
    n1, n2, M, ml, mu, bk, bg, boff, bdata, d0, flow_group, A, p, K = P
    c = n1 + n2
    x = np.empty(c)
    s = np.empty(c)
    for j in range(M):
        for a in range(c):
            v = y[j * c + a]
            x[a] = v if v > 0.0 else 0.0
        node_sources(x, p, K, s)  # noqa: F821 (defined by the generated module)
        for a in range(c):
            out[j * c + a] = s[a]
    ngroups = d0.shape[0]
    acc = np.empty((ngroups, M))
    for comp in range(n2):
        xin = s0[comp] + s1[comp] * (t - ta)
        col = n1 + comp
        acc[:, :] = 0.0
        for b in range(bk.shape[0]):  # each diagonal k: D[i, i - k] = d_k[min(i, i - k)]
            k = bk[b]
            g = bg[b]
            off = boff[b] + min(0, -k)
            for i in range(max(k, 0), M + min(k, 0)):
                acc[g, i] += bdata[off + i] * y[(i - k) * c + col]
        for i in range(M):
            total = 0.0
            for g in range(ngroups):
                v = acc[g, i] + xin * d0[g, i]
                total += v * (-(F / A)) if flow_group[g] else v
            out[i * c + col] = total + out[i * c + col]


def plant_jacobian(y, J, P, F):
    """d(plant_rhs)/dy at y in transposed LAPACK band storage ``J[j, mu + i - j]``, shape (n, ml + mu + 1)."""
    n1, n2, M, ml, mu, bk, bg, boff, bdata, d0, flow_group, A, p, K = P
    c = n1 + n2
    x = np.empty(c)
    Jb = np.empty((c, c))
    J[:, :] = 0.0
    for j in range(M):
        for a in range(c):
            v = y[j * c + a]
            x[a] = v if v > 0.0 else 0.0
        node_jacobian(x, p, K, Jb)  # noqa: F821 (defined by the generated module)
        for a in range(c):
            for b in range(c):
                row, cl = j * c + a, j * c + b
                J[cl, row - cl + mu] = Jb[a, b]
    for b in range(bk.shape[0]):
        k = bk[b]
        g = bg[b]
        sc = -(F / A) if flow_group[g] else 1.0
        for i in range(max(k, 0), M + min(k, 0)):
            dv = bdata[boff[b] + min(i, i - k)]
            for comp in range(n2):
                row, cl = i * c + n1 + comp, (i - k) * c + n1 + comp
                J[cl, row - cl + mu] += sc * dv


def band_lu(ab, kl, ku, piv):
    """LU factors in place of a band matrix, LAPACK's ``?gbtf2`` on the transposed storage ``ab[j, r] = AB[r, j]``.

    ``AB`` is what ``?gbtrf`` takes, kl + ku + 1 rows plus kl rows for the
    fill-in; a column of it is a row of ``ab``, contiguous in memory.
    Returns 0, or the first zero pivot + 1.
    """
    n = ab.shape[0]
    kv = ku + kl
    info = 0
    for j in range(n):
        for r in range(kl):
            ab[j, r] = 0.0
    ju = 0
    for j in range(n):
        km = min(kl, n - 1 - j)
        jp = 0
        best = -1.0
        for r in range(km + 1):
            v = ab[j, kv + r]
            m = abs(v.real) + abs(v.imag)
            if m > best:
                best, jp = m, r
        piv[j] = j + jp
        if ab[j, kv + jp] != 0.0:
            ju = max(ju, min(j + ku + jp, n - 1))
            if jp != 0:
                for cl in range(j, ju + 1):
                    tmp = ab[cl, kv + jp + j - cl]
                    ab[cl, kv + jp + j - cl] = ab[cl, kv + j - cl]
                    ab[cl, kv + j - cl] = tmp
            if km > 0:
                inv = 1.0 / ab[j, kv]
                for r in range(1, km + 1):
                    ab[j, kv + r] *= inv
                for cl in range(j + 1, ju + 1):
                    u = ab[cl, kv + j - cl]
                    if u != 0.0:
                        for r in range(1, km + 1):
                            ab[cl, kv + r + j - cl] -= ab[j, kv + r] * u
        elif info == 0:
            info = j + 1
    return info


def band_solve(ab, kl, ku, piv, b):
    """Solve in place with :func:`band_lu`'s factors (LAPACK ``?gbtrs``, no transpose)."""
    n = ab.shape[0]
    kv = ku + kl
    for j in range(n - 1):
        lm = min(kl, n - 1 - j)
        l = piv[j]
        if l != j:
            tmp = b[l]
            b[l] = b[j]
            b[j] = tmp
        bj = b[j]
        for r in range(1, lm + 1):
            b[j + r] -= ab[j, kv + r] * bj
    for j in range(n - 1, -1, -1):
        b[j] /= ab[j, kv]
        bj = b[j]
        for i in range(max(0, j - kv), j):
            b[i] -= ab[j, kv + i - j] * bj


def factor(JT, cval, ab, kl, ku, piv):
    """``cval I - J`` (J given transposed, ``JT[j, r] = J_band[r, j]``) into ``ab``, factored; band_lu's status."""
    n = JT.shape[0]
    w = JT.shape[1]
    for j in range(n):
        for r in range(w):
            ab[j, kl + r] = -JT[j, r]
        ab[j, kl + ku] += cval
    return band_lu(ab, kl, ku, piv)


def rms(x, scale):
    total = 0.0
    for i in range(x.shape[0]):
        v = x[i] / scale[i]
        total += v * v
    return math.sqrt(total / x.shape[0])


def predict_factor(h_abs, h_abs_old, error_norm, error_norm_old):
    if math.isnan(error_norm_old) or math.isnan(h_abs_old) or error_norm == 0.0:
        multiplier = 1.0
    else:
        multiplier = h_abs / h_abs_old * (error_norm_old / error_norm) ** 0.25
    if error_norm == 0.0:
        return math.inf if multiplier > 0 else 0.0
    return min(1.0, multiplier) * error_norm ** -0.25


def newton(t, y, h, Z0, Z, scale, W, LUr, pivr, LUc, pivc, kl, ku, newton_tol, P, F, s0, s1, ta, counts):
    """Simplified Newton iteration of the collocation system from Z0; (converged, iterations, rate), Z the last."""
    n = y.shape[0]
    M_real = MU_REAL / h
    M_complex = MU_COMPLEX / h
    Fv = np.empty((3, n))
    yi = np.empty(n)
    br = np.empty(n)
    bc = np.empty(n, np.complex128)
    dW = np.empty((3, n))
    c0 = RTI[1, 0] + 1j * RTI[2, 0]
    c1 = RTI[1, 1] + 1j * RTI[2, 1]
    c2 = RTI[1, 2] + 1j * RTI[2, 2]
    for i in range(3):
        for q in range(n):
            W[i, q] = RTI[i, 0] * Z0[0, q] + RTI[i, 1] * Z0[1, q] + RTI[i, 2] * Z0[2, q]
            Z[i, q] = Z0[i, q]
    dW_norm_old = math.nan
    rate = math.nan
    converged = False
    k = 0
    for k in range(NEWTON_MAXITER):
        finite = True
        for i in range(3):
            for q in range(n):
                yi[q] = y[q] + Z[i, q]
            plant_rhs(t + h * RC[i], yi, Fv[i], P, F, s0, s1, ta)
            counts[0] += 1
            for q in range(n):
                if not math.isfinite(Fv[i, q]):
                    finite = False
        if not finite:
            break
        for q in range(n):
            br[q] = Fv[0, q] * RTI[0, 0] + Fv[1, q] * RTI[0, 1] + Fv[2, q] * RTI[0, 2] - M_real * W[0, q]
            bc[q] = Fv[0, q] * c0 + Fv[1, q] * c1 + Fv[2, q] * c2 - M_complex * (W[1, q] + 1j * W[2, q])
        band_solve(LUr, kl, ku, pivr, br)
        band_solve(LUc, kl, ku, pivc, bc)
        total = 0.0
        for q in range(n):
            dW[0, q] = br[q]
            dW[1, q] = bc[q].real
            dW[2, q] = bc[q].imag
            for i in range(3):
                v = dW[i, q] / scale[q]
                total += v * v
        dW_norm = math.sqrt(total / (3 * n))
        if not math.isnan(dW_norm_old):
            rate = dW_norm / dW_norm_old
        if not math.isnan(rate) and (rate >= 1 or rate ** (NEWTON_MAXITER - k) / (1 - rate) * dW_norm > newton_tol):
            break
        for i in range(3):
            for q in range(n):
                W[i, q] += dW[i, q]
        for i in range(3):
            for q in range(n):
                Z[i, q] = RT[i, 0] * W[0, q] + RT[i, 1] * W[1, q] + RT[i, 2] * W[2, q]
        if dW_norm == 0 or (not math.isnan(rate) and rate / (1 - rate) * dW_norm < newton_tol):
            converged = True
            break
        dW_norm_old = dW_norm
    return converged, k + 1, rate


def dense_at(tq, t_old, t_now, y_old, Q, out):
    """The last step's collocation polynomial at time tq, into ``out`` (n,)."""
    x = (tq - t_old) / (t_now - t_old)
    p1 = x
    p2 = x * x
    p3 = p2 * x
    for q in range(out.shape[0]):
        out[q] = Q[q, 0] * p1 + Q[q, 1] * p2 + Q[q, 2] * p3 + y_old[q]


def workspace(n, ml, mu):
    """The arrays of one held interval: f, f_new, J, the two LU factors and pivots, Z, W, Q, six of n and Z0."""
    return (np.empty(n), np.empty(n), np.empty((n, ml + mu + 1)), np.empty((n, 2 * ml + mu + 1)),
            np.empty((n, 2 * ml + mu + 1), np.complex128), np.empty(n, np.int64), np.empty(n, np.int64),
            np.zeros((3, n)), np.empty((3, n)), np.zeros((n, 3)), np.empty(n), np.empty(n), np.empty(n),
            np.empty(n), np.empty(n), np.empty(n), np.zeros((3, n)))


def radau_segment(P, F, s0, s1, ta, tb, y, hs, counts, rtol, atol, t_eval, out_eval, t_seen, out_seen):
    """Integrate the held plant from (ta, y) to tb by Radau IIA; the status code (``DONE`` when it got there).

    ``y`` (n,) is advanced in place; ``hs`` = [h_abs, h_abs_old, error_norm_old]
    (NaN for none) carries the step-size controller from one interval to the
    next; ``counts`` = [nfev, njev, nlu, nsteps] accumulates.  The solution at
    each time of ``t_eval`` and of ``t_seen`` (both increasing, within (ta, tb])
    is written into the rows of ``out_eval`` and ``out_seen``.
    """
    ml, mu = P[3], P[4]
    n = y.shape[0]
    w = workspace(n, ml, mu)
    f, J, Q, y_old = w[0], w[2], w[9], w[10]
    flags = np.zeros(3, np.bool_)  # fresh (no step taken since the restart), LU factors valid, J current
    plant_rhs(ta, y, f, P, F, s0, s1, ta)
    plant_jacobian(y, J, P, F)
    counts[0] += 1
    counts[1] += 1
    flags[0], flags[2] = True, True
    if math.isnan(hs[0]):
        hs[0] = 1e-3 * (tb - ta)
    t, t_old = ta, ta
    ie = 0
    iseen = 0
    while t < tb:
        status, t_new = step(P, F, s0, s1, ta, tb, t, t_old, y, w, hs, counts, rtol, atol, flags)
        if status != DONE:
            return status
        t_old, t = t, t_new
        counts[3] += 1
        for q in range(n):
            if not math.isfinite(y[q]):
                return NOT_FINITE
        while ie < t_eval.shape[0] and t_eval[ie] <= t:
            dense_at(t_eval[ie], t_old, t, y_old, Q, out_eval[ie])
            ie += 1
        while iseen < t_seen.shape[0] and t_seen[iseen] <= t:
            dense_at(t_seen[iseen], t_old, t, y_old, Q, out_seen[iseen])
            iseen += 1
    return DONE


def step(P, F, s0, s1, ta, tb, t, t_old, y, w, hs, counts, rtol, atol, flags):
    """One accepted step from t (``BandedRadau.step``): (status, t_new); y, f, J, Q, y_old and hs updated."""
    f, f_new, J, LUr, LUc, pivr, pivc, Z, W, Q, y_old, y_new, scale, ZE, err, tmp, Z0 = w
    n = y.shape[0]
    min_step = 10 * abs(np.nextafter(t, math.inf) - t)
    h_abs, h_abs_old, error_norm_old = hs[0], hs[1], hs[2]
    h_start = hs[0]
    if h_abs < min_step:
        h_abs, h_abs_old, error_norm_old = min_step, math.nan, math.nan
    rejected = False
    while True:
        if h_abs < min_step:
            return TOO_SMALL, t
        t_new = min(t + h_abs, tb)
        h = t_new - t
        h_abs = h
        status, n_iter, rate = solve_stages(P, F, s0, s1, ta, t, t_old, h, y, w, counts, rtol, atol, flags)
        if status != DONE:
            return status, t
        if n_iter == 0:  # no convergence, with a current Jacobian
            h_abs *= 0.5
            flags[1] = False
            continue
        for q in range(n):
            y_new[q] = y[q] + Z[2, q]
            ZE[q] = (Z[0, q] * RE[0] + Z[1, q] * RE[1] + Z[2, q] * RE[2]) / h
            err[q] = f[q] + ZE[q]
        band_solve(LUr, P[3], P[4], pivr, err)
        for q in range(n):
            scale[q] = atol + max(abs(y[q]), abs(y_new[q])) * rtol
        error_norm = rms(err, scale)
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
        if rejected and error_norm > 1:
            for q in range(n):
                tmp[q] = y[q] + err[q]
            plant_rhs(t, tmp, err, P, F, s0, s1, ta)
            counts[0] += 1
            for q in range(n):
                err[q] += ZE[q]
            band_solve(LUr, P[3], P[4], pivr, err)
            error_norm = rms(err, scale)
        if error_norm > 1 or not math.isfinite(error_norm):
            fac = predict_factor(h_abs, h_abs_old, error_norm, error_norm_old) if math.isfinite(error_norm) \
                else MIN_FACTOR
            h_abs *= max(MIN_FACTOR, safety * fac)
            flags[1] = False
            rejected = True
            continue
        break
    fac = accept(P, F, s0, s1, ta, t_new, y, w, counts, flags, n_iter > 2 and rate > 1e-3,
                 min(MAX_FACTOR, safety * predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)))
    hs[1], hs[2], hs[0] = h_start, error_norm, h_abs * fac
    return DONE, t_new


def solve_stages(P, F, s0, s1, ta, t, t_old, h, y, w, counts, rtol, atol, flags):
    """The collocation system of a step of size h, Z into ``w``: (status, Newton iterations or 0 if none
    converged with a current Jacobian, rate); refactors and re-evaluates the Jacobian as ``BandedRadau`` does."""
    f, f_new, J, LUr, LUc, pivr, pivc, Z, W, Q, y_old, y_new, scale, ZE, err, tmp, Z0 = w
    ml, mu = P[3], P[4]
    n = y.shape[0]
    for i in range(3):
        if flags[0]:
            for q in range(n):
                Z0[i, q] = 0.0
        else:
            dense_at(t + h * RC[i], t_old, t, y_old, Q, tmp)
            for q in range(n):
                Z0[i, q] = tmp[q] - y[q]
    for q in range(n):
        scale[q] = atol + abs(y[q]) * rtol
    newton_tol = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    while True:
        if not flags[1]:
            counts[2] += 2
            if factor(J, MU_REAL / h, LUr, ml, mu, pivr) != 0 or factor(J, MU_COMPLEX / h, LUc, ml, mu, pivc) != 0:
                return SINGULAR, 0, math.nan
            flags[1] = True
        converged, n_iter, rate = newton(t, y, h, Z0, Z, scale, W, LUr, pivr, LUc, pivc, ml, mu, newton_tol,
                                         P, F, s0, s1, ta, counts)
        if converged:
            return DONE, n_iter, rate
        if flags[2]:
            return DONE, 0, rate
        plant_jacobian(y, J, P, F)
        counts[1] += 1
        flags[2] = True
        flags[1] = False


def accept(P, F, s0, s1, ta, t_new, y, w, counts, flags, recompute_jac, fac):
    """Take the step to ``t_new`` (y, f, Q, y_old; a new Jacobian when the iteration was slow); the step factor."""
    f, f_new, J, LUr, LUc, pivr, pivc, Z, W, Q, y_old, y_new, scale, ZE, err, tmp, Z0 = w
    if not recompute_jac and fac < 1.2:
        fac = 1.0
    else:
        flags[1] = False
    plant_rhs(t_new, y_new, f_new, P, F, s0, s1, ta)
    counts[0] += 1
    if recompute_jac:
        plant_jacobian(y_new, J, P, F)
        counts[1] += 1
        flags[2] = True
    else:
        flags[2] = False
    for q in range(y.shape[0]):
        Q[q, 0] = Z[0, q] * RP[0, 0] + Z[1, q] * RP[1, 0] + Z[2, q] * RP[2, 0]
        Q[q, 1] = Z[0, q] * RP[0, 1] + Z[1, q] * RP[1, 1] + Z[2, q] * RP[2, 1]
        Q[q, 2] = Z[0, q] * RP[0, 2] + Z[1, q] * RP[1, 2] + Z[2, q] * RP[2, 2]
        y_old[q] = y[q]
        y[q] = y_new[q]
        f[q] = f_new[q]
    flags[0] = False
    return fac


def react_node(x, h, p, K, k1, k2, k3, k4, xs, s):
    """One classical RK4 step of h (h) of a node's reactions ``dx/dt = K phi(x)``, in place on x (c,)."""
    c = x.shape[0]
    for stage in range(4):
        for a in range(c):
            if stage == 0:
                v = x[a]
            elif stage == 1:
                v = x[a] + 0.5 * h * k1[a]
            elif stage == 2:
                v = x[a] + 0.5 * h * k2[a]
            else:
                v = x[a] + h * k3[a]
            xs[a] = v if v > 0.0 else 0.0
        node_sources(xs, p, K, s)  # noqa: F821 (defined by the generated module)
        for a in range(c):
            if stage == 0:
                k1[a] = s[a]
            elif stage == 1:
                k2[a] = s[a]
            elif stage == 2:
                k3[a] = s[a]
            else:
                k4[a] = s[a]
    for a in range(c):
        x[a] = x[a] + h / 6.0 * (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a])


def characteristics_steps(xi, prev, n1, feed, dt, n_start, n_stop, t_out, k_out, X, p, K):
    """Steps n_start..n_stop-1 of the method of characteristics on the node-major grid ``xi`` (N+1, c), in place.

    Each step: react dt/2, shift the flowing components one cell, feed the inlet, react dt/2, feed it again (the
    splitting of :func:`fbr_core.solvers.characteristics.characteristics_simulate`).  The output rows ``X[k]``
    (component-major states at nodes 1..N) of the times ``t_out`` reached are interpolated linearly between
    steps.  Returns (status, next output row): ``NOT_FINITE`` if the state became non-finite at an output.
    """
    M1, c = xi.shape
    N = M1 - 1
    k1, k2, k3, k4, xs, s = np.empty(c), np.empty(c), np.empty(c), np.empty(c), np.empty(c), np.empty(c)
    for n in range(n_start, n_stop):
        prev[:, :] = xi
        for j in range(M1):
            react_node(xi[j], 0.5 * dt, p, K, k1, k2, k3, k4, xs, s)
        for j in range(N, 0, -1):
            for a in range(n1, c):
                xi[j, a] = xi[j - 1, a]
        for a in range(n1, c):
            xi[0, a] = feed[n + 1, a - n1]
        for j in range(M1):
            react_node(xi[j], 0.5 * dt, p, K, k1, k2, k3, k4, xs, s)
        for a in range(n1, c):
            xi[0, a] = feed[n + 1, a - n1]
        t, t_new = n * dt, (n + 1) * dt
        while k_out < t_out.shape[0] and t_out[k_out] <= t_new + 1e-9 * dt:
            w = (t_out[k_out] - t) / dt
            for a in range(c):
                for j in range(1, M1):
                    v = (1.0 - w) * prev[j, a] + w * xi[j, a]
                    if not math.isfinite(xi[j, a]):
                        return NOT_FINITE, k_out
                    X[k_out, a * N + j - 1] = v
            k_out += 1
    return DONE, k_out
