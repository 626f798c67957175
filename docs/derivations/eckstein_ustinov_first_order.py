"""Re-derivation of the first-order J2 short-periodic terms used by master/truth/mean_elements.py.

    pip install sympy && python docs/derivations/eckstein_ustinov_first_order.py

(sympy is not a dependency of the project; this script only documents the derivation.)
Gauss variational equations for the nonsingular elements (a, ex, ey, i, raan, u = argp + M)
with the J2 acceleration in R/T/N, r = a (1 - e cos M) and the true argument of latitude
theta = u + 2 e sin M to first order in e; each rate's zero-mean integral over u (dt = du / n),
plus -3/2 (1 / a) times the integral of da for u (the change of n with a).  Prints each term with
gamma = J2 (R_E / a)^2 and the secular rates; they agree with the Eckstein-Ustinov first-order
terms coded in master/truth/mean_elements.j2_short_period_corrections.
"""

import sympy as sp

a, ex, ey, i, lam, eps, mu, J2, Re, gam, z = sp.symbols("a e_x e_y i lambda epsilon mu J2 R_e gamma z", positive=True)
si, ci = sp.sin(i), sp.cos(i)
e_cos_m = eps * (ex * sp.cos(lam) + ey * sp.sin(lam))
e_sin_m = eps * (ex * sp.sin(lam) - ey * sp.cos(lam))
r = a * (1 - e_cos_m)
th = lam + 2 * e_sin_m
p, h, n = a, sp.sqrt(mu * a), sp.sqrt(mu / a**3)  # p = a (1 - e^2): e^2 dropped
e_sin_nu = eps * (ex * sp.sin(th) - ey * sp.cos(th))
e_cos_nu = eps * (ex * sp.cos(th) + ey * sp.sin(th))
k = mu * J2 * Re**2 / r**4
f_r = -sp.Rational(3, 2) * k * (1 - 3 * si**2 * sp.sin(th) ** 2)
f_t = -3 * k * si**2 * sp.sin(th) * sp.cos(th)
f_n = -3 * k * si * ci * sp.sin(th)
cot = ci / si
rates = {
    "a": 2 * a**2 / h * (e_sin_nu * f_r + p / r * f_t),
    "ex": (p * sp.sin(th) * f_r + ((p + r) * sp.cos(th) + r * eps * ex) * f_t) / h + r * eps * ey * sp.sin(th) * cot * f_n / h,
    "ey": (-p * sp.cos(th) * f_r + ((p + r) * sp.sin(th) + r * eps * ey) * f_t) / h - r * eps * ex * sp.sin(th) * cot * f_n / h,
    "i": r * sp.cos(th) * f_n / h,
    "raan": r * sp.sin(th) * f_n / (h * si),
    # u_dot - n = omega_dot + (M_dot - n); the 1/e terms combine into 1/(1 + eta) = 1/2 + O(e^2)
    "u": sp.Rational(1, 2) * (-p * e_cos_nu * f_r + (p + r) * e_sin_nu * f_t) / h - 2 * r * f_r / h - r * sp.sin(th) * cot * f_n / h,
}


def zero_mean_integral(expr):
    """(zero-mean antiderivative in u, mean) of a trigonometric polynomial in u."""
    e = sp.expand(sp.expand_trig(expr)).rewrite(sp.exp).subs(sp.exp(sp.I * lam), z)
    poly = sp.Poly(sp.expand(sp.powsimp(sp.expand(e)) * z**12), z)
    integral, mean = 0, 0
    for (power,), c in poly.terms():
        kk = power - 12
        if kk == 0:
            mean += c
        else:
            integral += c * z**kk / (sp.I * kk)
    return integral, mean


terms = {}
for name, rate in rates.items():
    integral, mean = zero_mean_integral(sp.expand(sp.series(rate, eps, 0, 2).removeO()))
    terms[name] = (integral / n, mean)
da_integral, _ = zero_mean_integral(sp.expand(terms["a"][0]))
terms["u"] = (terms["u"][0] - sp.Rational(3, 2) / a * da_integral, terms["u"][1])
for name, (term, mean) in terms.items():
    term = sp.expand(sp.expand_complex(sp.expand(term.subs(z, sp.exp(sp.I * lam))))).subs(J2, gam * a**2 / Re**2)
    print(f"d{name} =", sp.collect(sp.expand(sp.simplify(sp.expand(sp.trigsimp(term))).subs(eps, 1)), [ex, ey]))
    print(f"   secular rate of {name}:", sp.simplify(sp.expand_complex(mean).subs(eps, 1)))
