"""Background-grid mass properties of a poly-superquadric (paper §3.1, Eqs. 11-17).

Used as an independent check of the closed-form integrals in ``shapes.mass``; the solver itself
uses the closed form. Cell faces are aligned with the octant planes through the geometric origin,
so every cell lies in exactly one octant.
"""

import numpy as np

from polysq_cli.kernels._jit import jit


@jit
def inside_polysq(x, y, z, semi_axes, n1, n2):
    """True when the local point (x, y, z) is inside or on the poly-superquadric.

    Parameters
    ----------
    x, y, z : float
        Point in the shape's local geometric frame, m.
    semi_axes : (6,) float64
        rx+, rx-, ry+, ry-, rz+, rz- in m.
    n1, n2 : float
        Blockiness: n2 shapes the x-y cross-section, n1 the profile along z.
    """
    a = semi_axes[0] if x >= 0.0 else semi_axes[1]
    b = semi_axes[2] if y >= 0.0 else semi_axes[3]
    c = semi_axes[4] if z >= 0.0 else semi_axes[5]
    g = (abs(x / a) ** n2 + abs(y / b) ** n2) ** (n1 / n2) + abs(z / c) ** n1
    return g <= 1.0


@jit
def massgrid_moments(semi_axes, n1, n2, h, out):
    """Raw geometric moments of the shape by counting cubic cells of edge ``h``.

    A cell belongs to the body when its centre is inside (paper Eq. 11); its volume is then
    attributed to the centre (Eqs. 12-17 treat cells as point masses).

    Parameters
    ----------
    semi_axes : (6,) float64
        rx+, rx-, ry+, ry-, rz+, rz-, m.
    n1, n2 : float
        Blockiness parameters.
    h : float
        Cell edge, m. The paper uses one eighth of the smallest semi-axis.
    out : (10,) float64, written
        V, int x, int y, int z, int xx, int yy, int zz, int xy, int xz, int yz (dV), about the
        geometric origin, local frame; m^3, m^4 and m^5.

    Returns
    -------
    int
        Number of cells inside.
    """
    for k in range(10):
        out[k] = 0.0
    ixm = int(np.ceil(semi_axes[1] / h))
    ixp = int(np.ceil(semi_axes[0] / h))
    iym = int(np.ceil(semi_axes[3] / h))
    iyp = int(np.ceil(semi_axes[2] / h))
    izm = int(np.ceil(semi_axes[5] / h))
    izp = int(np.ceil(semi_axes[4] / h))
    count = 0
    for i in range(-ixm, ixp):
        x = (i + 0.5) * h
        for j in range(-iym, iyp):
            y = (j + 0.5) * h
            # Column sums in z first, so that the large outer sums add partial sums of similar size.
            nz = 0
            sz = 0.0
            szz = 0.0
            for k in range(-izm, izp):
                z = (k + 0.5) * h
                if inside_polysq(x, y, z, semi_axes, n1, n2):
                    nz += 1
                    sz += z
                    szz += z * z
            if nz == 0:
                continue
            count += nz
            out[0] += nz
            out[1] += nz * x
            out[2] += nz * y
            out[3] += sz
            out[4] += nz * x * x
            out[5] += nz * y * y
            out[6] += szz
            out[7] += nz * x * y
            out[8] += x * sz
            out[9] += y * sz
    cell = h * h * h
    for k in range(10):
        out[k] *= cell
    return count
