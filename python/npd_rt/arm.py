"""G(q) of the paper's two-link arm (section 4), pure Python.

Point masses at the link ends, angles from the horizontal:
G1 = m2 l2 g cos(q1+q2) + (m1+m2) l1 g cos q1, G2 = m2 l2 g cos(q1+q2),
which with the paper's parameters is eqs. (7)-(8)'s 23.52 and 140.14.
Written term for term in the order of crates/model/src/arm.rs (docs/laws.md), so
with the same C library cos the results are the same doubles.
"""

import math


def gravity(q, masses_kg, lengths_m, gravity_mps2):
    """Gravity torques G(q), N m."""
    m1, m2 = masses_kg
    l1, l2 = lengths_m
    g = gravity_mps2
    c1 = math.cos(q[0])
    c12 = math.cos(q[0] + q[1])
    return (
        m2 * l2 * g * c12 + (m1 + m2) * l1 * g * c1,
        m2 * l2 * g * c12,
    )
