# Yade 2023.02a level-set bed of cube-like superellipsoids (issue 7), driven by
# benchmarks/bench_peer_yade.py:   yade -n -j1 -x bed.py PARAMS.json RESULT.json
# PARAMS.json (written by the driver) holds the shape, material, dt, box, and the initial lattice
# (positions, orientations w,x,y,z) of polysq's bed("cube", n), so both codes start identically.
import json
import math
import sys
import time

from yade import O, Quaternion, Vector3, utils
from yade.wrapper import (Bo1_LevelSet_Aabb, Bo1_Wall_Aabb, ForceResetter, FrictMat,
                          Ig2_LevelSet_LevelSet_ScGeom, Ig2_Wall_LevelSet_ScGeom,
                          InsertionSortCollider, InteractionLoop, Ip2_FrictMat_FrictMat_MindlinPhys,
                          Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom_FrictPhys_CundallStrack,
                          Law2_ScGeom_MindlinPhys_Mindlin, NewtonIntegrator)

params_path, result_path = sys.argv[1], sys.argv[2]
P = json.load(open(params_path))
m = P["material"]
mat = O.materials.append(FrictMat(young=m["E"], poisson=m["nu"], density=m["density"],
                                  frictionAngle=math.atan(m["mu"]), label="grain"))
if P["law"] == "mindlin":
    ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(en=m["e"], es=m["e"])
    law2 = Law2_ScGeom_MindlinPhys_Mindlin()
else:  # linear spring-slider, as in Yade's own level-set examples
    ip2 = Ip2_FrictMat_FrictMat_FrictPhys()
    law2 = Law2_ScGeom_FrictPhys_CundallStrack(sphericalBodies=False)
newton = NewtonIntegrator(damping=P.get("numerical_damping", 0.0), gravity=(0, 0, -9.81))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_LevelSet_Aabb(), Bo1_Wall_Aabb()], verletDist=0),
    InteractionLoop([Ig2_LevelSet_LevelSet_ScGeom(), Ig2_Wall_LevelSet_ScGeom()], [ip2], [law2]),
    newton,
]
O.dt = P["dt"]

t0 = time.perf_counter()
rx, ry, rz = P["extents"]
tmpl = utils.levelSetBody("superellipsoid", extents=(rx, ry, rz), epsilons=tuple(P["epsilons"]),
                          spacing=P["spacing"], nSurfNodes=P["nSurfNodes"], nodesPath=2,
                          material=mat)
grid, dist = tmpl.shape.lsGrid, tmpl.shape.distField
for pos, q in zip(P["positions"], P["quats"]):
    O.bodies.append(utils.levelSetBody(center=Vector3(*pos), grid=grid, distField=dist,
                                       nSurfNodes=P["nSurfNodes"], nodesPath=2,
                                       orientation=Quaternion(*q), material=mat))
n = len(O.bodies)
h = P["half_width"]
for pos, axis in [((0, 0, 0), 2), ((-h, 0, 0), 0), ((h, 0, 0), 0), ((0, -h, 0), 1), ((0, h, 0), 1)]:
    O.bodies.append(utils.wall(pos, axis, material=mat))
t_build = time.perf_counter() - t0
b0 = O.bodies[0]
info = dict(volume=b0.shape.volume(), mass=b0.state.mass, n_surf_nodes=len(b0.shape.surfNodes),
            grid_points=list(b0.shape.lsGrid.nGP))

# settle as polysq's settle(): 3/4 of the time at 10 g, the rest at 1 g
t0 = time.perf_counter()
settle = P["settle"]
newton.gravity = (0, 0, -98.1)
O.run(max(1, int(0.75 * settle / O.dt)), True)
newton.gravity = (0, 0, -9.81)
O.run(max(1, int(0.25 * settle / O.dt)), True)
t_settle = time.perf_counter() - t0

O.run(5, True)
steps, chunk = P["steps"], max(1, P["steps"] // 10)
contacts, wall = [], 0.0
done = 0
while done < steps:
    k = min(chunk, steps - done)
    t0 = time.perf_counter()
    O.run(k, True)
    wall += time.perf_counter() - t0
    contacts.append(O.interactions.countReal())
    done += k
zs = [b.state.pos[2] for b in O.bodies if b.id < n]
i = next((i for i in O.interactions if i.isReal and i.id1 < n and i.id2 < n), None)
if i is not None:
    info["sample_contact"] = dict(refR1=i.geom.refR1, refR2=i.geom.refR2,
                                  penetration=i.geom.penetrationDepth, kn=i.phys.kn)
json.dump(dict(n=n, steps=steps, wall=wall, contacts=sum(contacts) / len(contacts),
               build_s=t_build, settle_s=t_settle, z_max=max(zs), z_mean=sum(zs) / n,
               max_penetration=max((i.geom.penetrationDepth for i in O.interactions if i.isReal),
                                   default=0.0), **info),
          open(result_path, "w"), indent=1)
