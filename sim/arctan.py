"""atan2 from IEEE basic operations alone, for floats and for numpy arrays, bit for bit the same.

A model agent's aimed trial takes an angle (``agents/msma.py``, ``ModelJointAgent._turned``) and its scalar twin the
same angle in floats (``agents/scalar.py``), and the two must agree bit for bit.  ``np.arctan2`` does not always agree
with ``math.atan2``: on CPUs with AVX-512 numpy's vectorised arctan2 differs from the C library's by an ulp now and
then.  Addition, multiplication, division and comparison are correctly rounded in numpy and in Python alike, so the
angle is computed here from them only, in the same order for both: Cephes' ``atan`` (the argument reduced to
|x| <= 0.66, a rational approximation, within a couple of ulps of the true value) and its quadrant rule.
No numpy at import: an agent process of a planar arm runs without it.
"""

from __future__ import annotations

PI = 3.14159265358979323846
PIO2 = 1.57079632679489661923
PIO4 = 7.85398163397448309616e-1
T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
MOREBITS = 6.123233995736765886130e-17
P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
     -1.228866684490136173410e2, -6.485021904942025371773e1)  # fmt: skip
Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2, 4.853903996359136964868e2,
     1.945506571482613964425e2)  # fmt: skip


def _reduced(x, z):
    """atan of the reduced argument ``x`` (z = x * x): the same operations on floats or arrays."""
    num = (((P[0] * z + P[1]) * z + P[2]) * z + P[3]) * z + P[4]
    den = ((((z + Q[0]) * z + Q[1]) * z + Q[2]) * z + Q[3]) * z + Q[4]
    return x * (z * num / den) + x


def atan2(y: float, x: float) -> float:
    """The angle of (x, y), in [-pi, pi]; on the x axis 0 or pi whatever the zeros' signs."""
    if x == 0.0:
        return PIO2 if y > 0.0 else -PIO2 if y < 0.0 else 0.0
    t = y / x
    a = -t if t < 0.0 else t
    if a > T3P8:
        base, r, extra = PIO2, -(1.0 / a), MOREBITS
    elif a > 0.66:
        base, r, extra = PIO4, (a - 1.0) / (a + 1.0), 0.5 * MOREBITS
    else:
        base, r, extra = 0.0, a, 0.0
    angle = base + (_reduced(r, r * r) + extra)
    angle = -angle if t < 0.0 else angle
    w = 0.0 if x > 0.0 else PI if y >= 0.0 else -PI
    return w + angle


def atan2_of(y, x):
    """``atan2`` elementwise over numpy arrays (broadcast), equal to it element by element."""
    import numpy as np

    zero = x == 0.0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a branch not taken may overflow, as in floats
        t = y / np.where(zero, 1.0, x)
        a = np.abs(t)
        big, mid = a > T3P8, (a > 0.66) & (a <= T3P8)
        r = np.where(big, -(1.0 / np.where(big, a, 1.0)), np.where(mid, (a - 1.0) / (a + 1.0), a))
    base = np.where(big, PIO2, np.where(mid, PIO4, 0.0))
    extra = np.where(big, MOREBITS, np.where(mid, 0.5 * MOREBITS, 0.0))
    angle = base + (_reduced(r, r * r) + extra)
    angle = np.where(t < 0.0, -angle, angle)
    w = np.where(x > 0.0, 0.0, np.where(y >= 0.0, PI, -PI))
    return np.where(zero, np.where(y > 0.0, PIO2, np.where(y < 0.0, -PIO2, 0.0)), w + angle)
