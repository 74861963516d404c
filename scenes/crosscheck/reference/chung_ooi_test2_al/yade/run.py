# YADE 2023.02a script written by jamdem 0.1.0 (`jamdem export --to yade`)
# scene: scenes/chung_ooi/test2_al.toml
# run:   yade -j1 -n -x run.py
# note: rigid walls: their YADE material gets E = 1e16 Pa (compliance below 1e-6 of the spheres')
import math

DT = 1.0747277642384734e-6
SKIN = 2.0000000000000004e-2
GRAVITY = (0e0, 0e0, 0e0)
# materials: jamdem's, then one per wall
mats = []
mats.append(O.materials.append(FrictMat(young=7e10, poisson=3e-1, density=2.699e3, frictionAngle=math.atan(0e0), label='al_alloy')))
mats.append(O.materials.append(FrictMat(young=1e16, poisson=2.5e-1, density=1000.0, frictionAngle=0.5, label='wall_floor')))
EN = MatchMaker(matches=[(mats[0], mats[0], 1e0), (mats[0], mats[1], 1e0)])
MU = MatchMaker(matches=[(mats[0], mats[0], math.atan(0e0)), (mats[0], mats[1], math.atan(0e0))])
# every restitution is 1: no damping at all (en omitted)
ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(frictAngle=MU)

# spheres, in jamdem id order (YADE body id = jamdem id)
for line in open('particles.csv').read().split('\n')[1:]:
    if not line.strip():
        continue
    c = line.split(',')
    i = O.bodies.append(sphere((float(c[1]), float(c[2]), float(c[3])), float(c[10]), material=mats[int(c[11])]))
    assert i == int(c[0])
    O.bodies[i].state.vel = Vector3(float(c[4]), float(c[5]), float(c[6]))
    O.bodies[i].state.angVel = Vector3(float(c[7]), float(c[8]), float(c[9]))
NSPH = len(O.bodies)

# walls (infinite planes, both sides)
WALLS = []
WALLS.append(O.bodies.append(utils.wall(0e0, axis=2, sense=0, material=mats[1])))
W0 = [Vector3(O.bodies[w].state.pos) for w in WALLS]

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=SKIN),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()], [ip2], [Law2_ScGeom_MindlinPhys_Mindlin()]),
    PyRunner(iterPeriod=1, command='rec()', initRun=True),
    NewtonIntegrator(damping=0.0, gravity=GRAVITY),
]
O.dt = DT

EVERY = 1
stage = ''
probes = open('probes.csv', 'w')
probes.write('step,time_s,stage,p0_x,p0_y,p0_z,p0_vx,p0_vy,p0_vz,p0_fx,p0_fy,p0_fz\n')
def rec():
    vals = [O.bodies[0].state.pos[0], O.bodies[0].state.pos[1], O.bodies[0].state.pos[2], O.bodies[0].state.vel[0], O.bodies[0].state.vel[1], O.bodies[0].state.vel[2], O.forces.f(0)[0], O.forces.f(0)[1], O.forces.f(0)[2]]
    probes.write('%d,%.17g,%s' % (O.iter, O.time, stage) + ''.join(',%.17g' % v for v in vals) + '\n')

# stages
stage = 'impact'
O.bodies[WALLS[0]].state.vel = Vector3(0e0, 0e0, 0e0)
O.run(1489, True)
probes.close()

# final state, jamdem's final.csv columns
with open('final.csv', 'w') as f:
    f.write('id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material\n')
    for i in range(NSPH):
        b = O.bodies[i]
        x, v, w = b.state.pos, b.state.vel, b.state.angVel
        f.write('%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d\n' % (i, x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2], b.shape.radius, mats.index(b.material.id)))
