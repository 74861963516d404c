"""An independent fit of JC-p (eq. 3, docs/PHYSICS.md §6) with SciPy's least_squares, for
tests/calibration.rs: the same relative residuals, parametrisation and start as
src/calibration/fit.rs, so the constants must agree with jamdem fit's to 1e-6 relative.

    python3 tests/py/fit_scipy.py CURVES.csv START.json OUT.json

CURVES.csv: strain, stress_pa, vacuum_pa, rate (signed, compression positive: the rows of
one branch only). START.json: {"start": [8 constants in Table 1's order and units],
"rate_ref": ε̇₀, "strain_min": floor}. Every constant is free (the test's data have four
vacuums and three rates). Writes OUT.json: {"constants": [...], "cost": ½Σr², "nfev": n}.
"""
import csv
import json
import sys

import numpy as np
from scipy.optimize import least_squares

curves, start_path, out_path = sys.argv[1:4]
cfg = json.load(open(start_path))
rows = list(csv.DictReader(open(curves)))
eps = np.array([abs(float(r["strain"])) for r in rows])
sig = np.array([abs(float(r["stress_pa"])) for r in rows]) / 1e6  # MPa
p = np.array([float(r["vacuum_pa"]) for r in rows]) / 1e6  # MPa
rate = np.array([float(r["rate"]) for r in rows])
keep = (eps >= cfg["strain_min"]) & (sig > 0)
eps, sig, p, rate = eps[keep], sig[keep], p[keep], rate[keep]
L = np.log(rate / cfg["rate_ref"])
p_lo, p_hi = p.min(), p.max()
w = p_hi - p_lo


# θ = [ln n(p_lo), ln n(p_hi), α, β, Ψ, γ, Ξ, μ] with n(p) = Υ − χp.
def constants(th):
    na, nb = np.exp(th[0]), np.exp(th[1])
    chi = (na - nb) / w
    ups = na + chi * p_lo
    a, b, psi, g, xi, mu = th[2:]
    return np.array([a, b, psi, g, ups, chi, xi, mu])


def dconst(th):
    na, nb = np.exp(th[0]), np.exp(th[1])
    d = np.zeros((8, 8))
    d[5, 0], d[5, 1] = na / w, -nb / w
    d[4, 0], d[4, 1] = na * p_hi / w, -nb * p_lo / w
    for j, k in enumerate([0, 1, 2, 3, 6, 7]):
        d[k, 2 + j] = 1.0
    return d


def parts(c):
    a, b, psi, g, ups, chi, xi, mu = c
    n = ups - chi * p
    pw = eps**n
    mod = psi + g * p
    q = a + b * p + mod * pw
    r = 1 + (xi - mu * p) * L
    return q, r, pw, mod


def residuals(th):
    q, r, _, _ = parts(constants(th))
    return (q * r - sig) / sig


def jacobian(th):
    c = constants(th)
    q, r, pw, mod = parts(c)
    dn = mod * pw * np.log(eps) * r
    jc = np.column_stack([r, p * r, pw * r, p * pw * r, dn, -p * dn, q * L, -p * q * L]) / sig[:, None]
    return jc @ dconst(th)


s = np.array(cfg["start"], dtype=float)
th0 = np.array([np.log(s[4] - s[5] * p_lo), np.log(s[4] - s[5] * p_hi), s[0], s[1], s[2], s[3], s[6], s[7]])
res = least_squares(residuals, th0, jac=jacobian, method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=100000)
if not res.success:
    sys.exit(f"least_squares failed: {res.message}")
json.dump({"constants": constants(res.x).tolist(), "cost": float(res.cost), "nfev": int(res.nfev)}, open(out_path, "w"))
