"""Aerodynamic build-up, paper Eq. A1-A3.

C_D = f(alpha, delta_e)                                     (A1)
C_L = g(alpha, delta_e) + C_L,alphadot * alphadot_hat + C_L,q * q_hat   (A2)
C_M = m(alpha, delta_e) + C_M,alphadot * alphadot_hat + C_M,q * q_hat   (A3)

with alphadot_hat = alphadot c / (2V), q_hat = q c / (2V) [rad]. The tables take angles in
degrees (Appendix A); the derivatives are per radian of the non-dimensional rates.
"""

from hera_sym.core.units import DEG_PER_RAD


def static_coefficients(tables, alpha, delta_e, lift_scale=1.0):
    """Tabulated parts g, f, m of Eq. A1-A3 at alpha, delta_e [rad] -> (C_L, C_D, C_M) [-].

    ``lift_scale`` multiplies the lift table (a design parameter that scales C_L,max).
    """
    a_deg = alpha * DEG_PER_RAD
    de_deg = delta_e * DEG_PER_RAD
    cl = lift_scale * tables("CL", a_deg, de_deg)
    cd = tables("CD", a_deg, de_deg)
    cm = tables("CM", a_deg, de_deg)
    return cl, cd, cm


def rate_terms(aero_const, q, speed, chord):
    """Pitch-rate parts of C_L and C_M (Eq. A2-A3) and the alpha-dot derivatives.

    Returns (dCL_q, dCM_q, CL_alphadot_per_radps, CM_alphadot_per_radps): the last two
    multiply alphadot [rad/s] directly (they include c/(2V)).
    """
    k = chord / (2.0 * speed)
    return (aero_const["CL_q"] * q * k, aero_const["CM_q"] * q * k,
            aero_const["CL_alphadot"] * k, aero_const["CM_alphadot"] * k)
