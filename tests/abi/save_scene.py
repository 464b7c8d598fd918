"""Child of test_selfcheck.py: saves a small scene holding both engines (built by the good plugin)."""
import sys

from yade import utils

O.bodies.append([utils.sphere((0, 0, z), 1e-3) for z in (0.001, 0.003)])
O.bodies.append(utils.sphere((0, 0, 0.002), 2e-3))
O.engines = [ForceResetter(), LayerRestoringForce(radiusThreshold=1.5e-3, gravityZ=0),
             VelocityProfileStabilizer(profile="linear", U=1, H=0.01), NewtonIntegrator()]
O.dt = 1e-6
O.save(sys.argv[1])
