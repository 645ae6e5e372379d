r"""How well the measured tests determine the fitted parameters: the linearised covariance at the result.

Pure NumPy functions of the residual Jacobian; nothing here knows a model (the rigid ring's
couplings, the flexible ring's parameters and the geometry ratios are all just columns).
`jaxtyre.fit` calls `summarise` on every fit, with the Jacobian from
`identify.make_force_residuals` and `identify.residual_jacobian` (forward mode, the tests
built alike solved as one batch).

**Residuals.** $r_i(u)$: simulated minus measured $F_x$ and $F_z$ (N) at every sample of
each test's window, grouped by test and channel, $g = (\text{test}, F_x | F_z)$, $n_g$
samples each, $N = \sum_g n_g$ in all. These are the data; the peak features of the loss
are functions of the same samples and are not counted again. $J_{ij} = \partial r_i / \partial u_j$
at the result, $u$ the search's normalised coordinates (`identify.Space`), $p$ their number.

**Noise.** One variance per group, the degrees of freedom shared out in proportion to the
samples:
$$\hat\sigma_g^2 = \frac{\mathrm{RSS}_g}{n_g - p\,n_g/N}, \qquad \mathrm{RSS}_g = \sum_{i \in g} r_i^2,$$
(N$^2$; at least `SIGMA_FLOOR`$^2$: an exact fit of clean data would divide by zero). This
takes the residual at the result as noise: a model error that the parameters cannot
remove counts as noise too (it widens the intervals; it does not bias them smaller).
Each row is weighted by $1/\hat\sigma_g$: $\tilde J = \operatorname{diag}(1/\hat\sigma_{g(i)})\,J$.

**Log-parameter coordinates.** With $x_j = \ln\theta_j$ (a linear coordinate, `Space.linear`:
$x_j = \theta_j$) and $T = \partial x / \partial u$ ($T_{jj} = h_j - l_j$ for a plain log
coordinate; a full block for a series pair), the Jacobian in $x$ is $A = \tilde J\, T^{-1}$
(dimensionless per unit of $\ln\theta$).

**Covariance by SVD.** $A = U S V^T$, $s_1 \ge s_2 \ge \dots$; a singular value with
$s_k \le$ `rcond` $s_1$ (default `RCOND` = 1e-6) is *undetermined* (the data cannot tell
the direction $v_k$ from zero: its standard deviation would be a million times the best
determined combination's, beyond what float64 forward-mode derivatives resolve), and left
out of
$$C = \sum_{k:\ s_k > \mathrm{rcond}\,s_1} v_k v_k^T / s_k^2 \quad (= (\tilde J^T \tilde J)^{-1} \text{ in } x \text{ when none is}),$$
the covariance of $x$ (ln units$^2$). Per parameter: `std_log` $= \sqrt{C_{jj}}$, the standard
deviation of $\ln\theta_j$ ($\approx$ the relative 1-sigma error; for a linear coordinate the
standard deviation of $\theta_j$ itself, in its own unit); the 95 % interval
$[\theta_j e^{-1.96 s}, \theta_j e^{1.96 s}]$ (linear: $\theta_j \pm 1.96 s$); the correlation
$C_{ij} / \sqrt{C_{ii} C_{jj}}$. A parameter whose unit vector has a part larger than
`LOAD_TOL` (0.1) in the undetermined directions ($\sqrt{\sum_{k\ \mathrm{undet.}} v_{jk}^2}$) is
*not determined*: no std, no interval (None), and its correlations None.

**Rules.** `at_bound`: $u_j$ within `AT_BOUND` (1e-3) of 0 or 1 (the bounds' lower or upper
end; the linearisation assumes an interior optimum, so the interval there is not one).
`identifiable`: determined, not at a bound, and `std_log` < `STD_LOG_MAX` (0.1, about
10 % relative at one sigma; a linear coordinate: std < 0.05 of its bound range $h_j - l_j$).

**Free directions.** Every determined right singular vector $v_k$ whose standard deviation
$1/s_k$ exceeds `STD_FREE` (1.0 in ln units: the data pin that combination to no better
than a factor $e$), then the undetermined subspace in the basis that names the fewest
parameters (`sparse_basis`; its SVD basis is any rotation of it). Each is a combination of
ln-parameters scaled so that its largest coefficient is +1, naming the parameters whose
coefficient is at least `LEAD` (0.2) in size: "k_cr: not determined", "k_theta and c_theta:
only ln k_theta + 0.98 ln c_theta is determined" (the combination within the pair orthogonal
to the free one), "ln a - 0.52 ln b + 0.31 ln c is not determined"; a poorly determined one
gives its std.

This is the local (Gauss-Newton) picture at the result: it assumes the result is the
least-squares optimum of these residuals, the noise independent between samples, and the
model linear over the interval; a loss other than `trace` has its optimum elsewhere, and the
intervals are then those of the trace residuals at that point.
"""

from __future__ import annotations

import math

import numpy as np

RCOND = 1e-6  # singular values below RCOND * s_max: undetermined (numerically: no information)
STD_LOG_MAX = 0.1  # identifiable: std of ln theta below this (about 10 % at one sigma)
LINEAR_STD_MAX = 0.05  # identifiable, linear coordinate: std below this fraction of the bound range
AT_BOUND = 1e-3  # |u - 0| or |u - 1| below this: at a bound
LOAD_TOL = 0.1  # a parameter's part in the undetermined directions beyond this: not determined
STD_FREE = 1.0  # directions with a std (ln units) above this are listed as free too
LEAD = 0.2  # a free direction names the parameters with a coefficient at least this (largest 1)
SIGMA_FLOOR = 1e-9  # N: the smallest noise standard deviation a group is given
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def noise(r, groups, n_params: int):
    """`(sigma, n, dof)` per group (index order): the noise standard deviation
    $\\sqrt{\\mathrm{RSS}_g / (n_g - p\\,n_g/N)}$ (at least `SIGMA_FLOOR`), the group's samples
    and its share of the degrees of freedom. `r` residuals, `groups` their group index (0 ..)."""
    r, groups = np.asarray(r, float), np.asarray(groups, int)
    k = int(groups.max()) + 1 if groups.size else 0
    n = np.bincount(groups, minlength=k).astype(float)
    rss = np.bincount(groups, weights=r * r, minlength=k)
    total = n.sum()
    if total <= n_params:
        raise ValueError(f"uncertainty: {int(total)} residuals cannot determine {n_params} parameters")
    dof = n - n_params * n / total
    sigma = np.sqrt(np.where(dof > 0, rss / np.where(dof > 0, dof, 1.0), 0.0))
    return np.maximum(sigma, SIGMA_FLOOR), n.astype(int), dof


def _null_completion(vt, p: int):
    """`vt` (r x p, orthonormal rows) completed to p x p with a basis of its complement."""
    if vt.shape[0] >= p:
        return vt
    q, _ = np.linalg.qr(vt.T, mode="complete")
    return np.vstack([vt, q[:, vt.shape[0]:].T])


def sparse_basis(M):
    """A basis of the row space of `M` (m x p) in reduced row echelon form with complete pivoting:
    each row 1 at its own pivot column and 0 at the others' (the undetermined directions are a
    subspace, their SVD basis any rotation of it: this one names as few parameters as it can)."""
    M = np.array(M, dtype=float)
    m, p = M.shape
    free_cols = np.ones(p, bool)
    for i in range(m):
        sub = np.abs(M[i:, :]) * free_cols
        r, c = np.unravel_index(int(np.argmax(sub)), sub.shape)
        if sub[r, c] == 0.0:
            return M[:i]
        M[[i, i + r]] = M[[i + r, i]]
        M[i] /= M[i, c]
        for k in range(m):
            if k != i:
                M[k] -= M[k, c] * M[i]
        M[np.abs(M) < 1e-12] = 0.0
        free_cols[c] = False
    return M


def _term(name: str, c: float, first: bool, linear: bool) -> str:
    sym = name if linear else f"ln {name}"
    mag = abs(c)
    coef = "" if math.isclose(mag, 1.0, abs_tol=5e-3) else f"{mag:.2g} "
    if first:
        return ("- " if c < 0 else "") + coef + sym
    return (" - " if c < 0 else " + ") + coef + sym


def _combination(coefs: dict, linear: dict) -> str:
    """`coefs` {name: coefficient} as text, in the parameters' order (never by magnitude: near ties
    would flip with rounding)."""
    items = list(coefs.items())
    return "".join(_term(n, c, i == 0, linear[n]) for i, (n, c) in enumerate(items))


def _unit_lead(v):
    """`v` scaled so its largest |component| is +1."""
    i = int(np.argmax(np.abs(v)))
    return v / v[i]


def free_direction(v, names, linear, std, undetermined: bool, lead: float = LEAD) -> dict:
    """One free direction `v` (a right singular vector over `names`) as words and numbers."""
    linear = dict(zip(names, linear))
    w = _unit_lead(np.asarray(v, float))
    lead_idx = [j for j in range(w.size) if abs(w[j]) >= lead]  # in the parameters' order
    coefs = {names[j]: float(w[j]) for j in lead_idx}
    std_text = "" if std is None else f"{std:.2g}"
    if len(lead_idx) == 1:
        (a,) = coefs
        text = f"{a}: not determined" if undetermined else \
            f"{a}: poorly determined (std of {_combination({a: 1.0}, linear)} {std_text})"
    elif len(lead_idx) == 2:
        a, b = coefs
        det = _unit_lead(np.array([coefs[b], -coefs[a]]))  # orthogonal to the free one, in the pair
        only = _combination({a: float(det[0]), b: float(det[1])}, linear)
        text = f"{a} and {b}: only {only} is determined" if undetermined else \
            f"{a} and {b}: {_combination(coefs, linear)} is poorly determined (std {std_text})"
    else:
        text = f"{_combination(coefs, linear)} is not determined" if undetermined else \
            f"{_combination(coefs, linear)} is poorly determined (std {std_text})"
    return {"text": text, "combination": coefs, "std_log": std, "undetermined": bool(undetermined)}


def summarise(J, r, groups, names, values, u, dx_du, linear=None, group_names=None, rcond: float = RCOND) -> dict:
    """The uncertainty of the fitted parameters from the residual Jacobian (see the module docstring).

    `J` (n x p): d residual / d u at the result; `r` (n): the residuals (N); `groups` (n): their
    group index (test, channel); `names`, `values` (p): the free parameters and their fitted
    values; `u` (p): their normalised coordinates; `dx_du` (p x p): d x / d u, x = ln theta
    (theta for a `linear` one); `group_names`: a label per group (e.g. (test, "Fx")).

    Returns `{"parameters": {name: {value, std_log, ci95, identifiable, at_bound, bound,
    determined, linear}}, "correlation": {names, matrix}, "free_directions": [...], "noise":
    [...], "singular_values": [...], "method": {...}}` (plain Python: floats, None, bools).
    """
    J, r = np.asarray(J, float), np.asarray(r, float)
    groups = np.asarray(groups, int)
    names = tuple(names)
    p = len(names)
    values, u = np.asarray(values, float), np.asarray(u, float)
    T = np.asarray(dx_du, float)
    linear = np.zeros(p, bool) if linear is None or len(linear) == 0 else np.asarray(linear, bool)
    if J.shape != (r.size, p) or groups.shape != r.shape or T.shape != (p, p):
        raise ValueError(f"uncertainty: J {J.shape}, r {r.shape}, groups {groups.shape}, dx_du {T.shape} "
                         f"do not fit {p} parameters")
    sigma, n_g, dof = noise(r, groups, p)
    A = (J / sigma[groups][:, None]) @ np.linalg.inv(T)
    if not np.all(np.isfinite(A)):
        raise ValueError("uncertainty: the residual Jacobian is not finite at the result")
    _, s, vt = np.linalg.svd(A, full_matrices=False)
    vt = _null_completion(vt, p)
    s = np.concatenate([s, np.zeros(p - s.size)])
    s_max = float(s[0]) if p else 0.0
    undet = s <= rcond * s_max if s_max > 0 else np.ones(p, bool)
    inv2 = np.where(undet, 0.0, 1.0 / np.where(undet, 1.0, s) ** 2)
    C = (vt.T * inv2) @ vt
    load = np.sqrt(np.sum(vt[undet] ** 2, axis=0)) if undet.any() else np.zeros(p)
    determined = load <= LOAD_TOL
    std = np.where(determined, np.sqrt(np.maximum(np.diag(C), 0.0)), np.inf)

    params = {}
    for j, n in enumerate(names):
        bound = "lower" if u[j] <= AT_BOUND else "upper" if u[j] >= 1.0 - AT_BOUND else None
        if determined[j]:
            s_j = float(std[j])
            ci = [values[j] - Z95 * s_j, values[j] + Z95 * s_j] if linear[j] else \
                [values[j] * math.exp(-Z95 * s_j), values[j] * math.exp(Z95 * s_j)]
            limit = LINEAR_STD_MAX * abs(T[j, j]) if linear[j] else STD_LOG_MAX
            ok = bound is None and s_j < limit
        else:
            s_j, ci, ok = None, None, False
        params[n] = {"value": float(values[j]), "std_log": s_j, "ci95": None if ci is None else [float(x) for x in ci],
                     "identifiable": bool(ok), "at_bound": bound is not None, "bound": bound,
                     "determined": bool(determined[j]), "linear": bool(linear[j])}

    corr = []
    for i in range(p):
        row = []
        for j in range(p):
            if not (determined[i] and determined[j]):
                row.append(1.0 if i == j else None)
            elif i == j:
                row.append(1.0)
            else:
                d = math.sqrt(C[i, i] * C[j, j])
                row.append(float(np.clip(C[i, j] / d, -1.0, 1.0)) if d > 0 else None)
        corr.append(row)

    free = [free_direction(v, names, linear, 1.0 / float(s[k]), False) for k, v in enumerate(vt)
            if not undet[k] and 1.0 / float(s[k]) > STD_FREE]
    if undet.any():  # the undetermined subspace in its sparsest basis (its SVD basis is any rotation of it)
        free += [free_direction(v, names, linear, None, True) for v in sparse_basis(vt[undet])]

    labels = list(group_names) if group_names is not None else [str(g) for g in range(sigma.size)]
    return {
        "parameters": params,
        "correlation": {"names": list(names), "matrix": corr},
        "free_directions": free,
        "noise": [{"group": list(lab) if isinstance(lab, tuple) else lab, "sigma": float(sg), "n": int(ng),
                   "dof": float(dg)} for lab, sg, ng, dg in zip(labels, sigma, n_g, dof)],
        "singular_values": [float(x) for x in s],
        "method": {"residuals": "simulated - measured Fx, Fz (N) at every sample of each test's window",
                   "noise": "sigma_g^2 = RSS_g / (n_g - p n_g / N) per test and channel",
                   "rcond": rcond, "std_log_max": STD_LOG_MAX, "at_bound": AT_BOUND, "load_tol": LOAD_TOL,
                   "std_free": STD_FREE, "z95": Z95, "parameters": p, "residuals_n": int(r.size)},
    }


def comment(entry: dict) -> str:
    """The note `fitted.toml` carries beside one fitted parameter (an entry of `summarise`'s
    "parameters"): its 1-sigma relative error, or why there is none."""
    if entry["at_bound"]:
        return f"at the {entry['bound']} bound"
    if not entry["determined"]:
        return "not determined by these tests"
    return spread(entry["std_log"], entry["linear"]) + " (1 sigma)"


def spread(s: float, linear: bool = False) -> str:
    """A standard deviation as words: of ln theta below 0.5 as a percentage (`+- 3.1 %`), beyond
    as a factor either way (`a factor 6 either way`, e^s); a linear coordinate's as it is."""
    if linear:
        return f"+- {s:.3g}"
    if s >= 0.5:
        return f"a factor {math.exp(min(s, 700.0)):.2g} either way"
    pct = 100.0 * s
    return f"+- {pct:.0f} %" if pct >= 10 else f"+- {pct:.2g} %"
