"""A few frames of a small SPlisHSPlasH 2.19 dam break (pysplishsplash) with its own VTK
particle export, for tests/test_surface_sources.py: a 0.3 x 0.38 x 0.4 m column of water
(particle radius 0.025 m, spacing 0.05 m, y up) in a closed 1 x 1 x 0.5 m box, DFSPH,
0.3 s at 20 fps: out/vtk/ParticleData_Fluid_1.vtk ... _7.vtk.

    python tests/splishsplash_particles.py WORKDIR

Run in a child process (SPlisHSPlasH keeps global state), with libGLdispatch preloaded
as benchmarks/splishsplash_dambreak.py explains."""

import json
import os
import sys

RADIUS = 0.025  # m; the spacing is twice this
BLOCK = ([-0.45, 0.02, -0.2], [-0.15, 0.4, 0.2])  # the column, y up


def main(work):
    import pysplishsplash as sph

    box = os.path.join(os.path.dirname(sys.executable), "data", "models", "UnitBox.obj")
    scene = {
        "Configuration": {"particleRadius": RADIUS, "gravitation": [0, -9.81, 0],
                          "boundaryHandlingMethod": 2, "simulationMethod": 4,
                          "timeStepSize": 0.005, "cflMethod": 1, "cflFactor": 1,
                          "cflMaxTimeStepSize": 0.005, "stopAt": 0.3,
                          "enablePartioExport": False, "enableVTKExport": True,
                          "dataExportFPS": 20, "particleAttributes": "velocity;density",
                          "enableStateExport": False, "enableRigidBodyExport": False,
                          "enableRigidBodyVTKExport": False},
        "Materials": [{"id": "Fluid", "density0": 1000}],
        "RigidBodies": [{"geometryFile": box, "translation": [0, 0.5, 0],
                         "rotationAxis": [1, 0, 0], "rotationAngle": 0,
                         "scale": [1.0, 1.0, 0.5], "isDynamic": False, "isWall": True,
                         "mapInvert": True, "mapThickness": 0.0, "mapResolution": [20, 20, 10]}],
        "FluidBlocks": [{"id": "Fluid", "denseMode": 0, "start": BLOCK[0], "end": BLOCK[1]}],
    }
    os.makedirs(work, exist_ok=True)
    path = os.path.join(work, "scene.json")
    with open(path, "w") as f:
        json.dump(scene, f)
    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=path, useCache=False, outputDir=os.path.join(work, "out"),
              initialPause=False, useGui=False, stopAt=0.3)
    base.initSimulation()
    base.runSimulation()
    base.cleanup()


if __name__ == "__main__":
    main(sys.argv[1])
