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

# Columns of the particle-particle contact history table (C, N_HIST).
H_SHEAR_X = 0  # tangential spring (world frame, m), used by the contact law
H_SHEAR_Y = 1
H_SHEAR_Z = 2
H_X0_X = 3  # last midway point in body i's geometric frame (m), for the warm start
H_X0_Y = 4
H_X0_Z = 5
H_MU = 6  # last Newton multiplier mu
H_OCT = 7  # last accepted octant pair 8 ki + kj (-1: none)
H_WARM = 8  # 1.0 when columns H_X0_* .. H_OCT hold the pair's last solution (warm start)
H_ROLL_X = 9  # elastic-plastic rolling spring: torque on body i scaled to R* (world, N m)
H_ROLL_Y = 10
H_ROLL_Z = 11
# Separation certificate of a pair apart (m): the bodies are disjoint while the sum of their
# paths (kernels.pose.pose_path) stays below it (geom_pairs). 0: none.
H_SEP = 12
# Common gauge t at the last midway point (H_X0_*): the warm start's gauge, from which the
# general solve takes its first roots (shapefn._root). 0: none.
H_GAUGE = 13
N_HIST = 14

# Status of one contact evaluation (geom_sq.midway_solve uses the same codes).
ST_CONVERGED = 0
ST_MAX_ITER = 1
ST_SINGULAR = 2
ST_NOT_FINITE = 3
ST_SEPARATED = 4  # bounding spheres apart: no solve was needed
