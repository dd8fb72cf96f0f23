"""Class ids shared by kernels and orchestration.

Shape classes are ordered by cost: a pair of bodies uses the kernel of the higher class.
"""

SPHERE = 0
ELLIPSOID = 1
SQ = 2
POLYSQ = 3

SHAPE_CLASS_NAMES = ("sphere", "ellipsoid", "sq", "polysq")

# Layout of the (S, 6) semi-axes table: rx+, rx-, ry+, ry-, rz+, rz-.
AX_XP = 0
AX_XM = 1
AX_YP = 2
AX_YM = 3
AX_ZP = 4
AX_ZM = 5
