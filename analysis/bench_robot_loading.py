"""Time to load robots: the bundled arms and the test fixtures shaped like published descriptions.

Each load parses the model once, and a second time when overrides are given (the joint order,
which overrides given as arrays refer to, is known only after ``Finalize``). ``make_plant`` with
a SceneGraph parses again and, for files with ``.stl`` collision meshes, rewrites the text first.

    python analysis/bench_robot_loading.py [--repeats 5]
"""

import argparse
import logging
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
PACKAGES = {"acme_arm_description": str(FIXTURES / "acme_arm_description")}


def _best(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    logging.getLogger("drake_topt.robot").setLevel(logging.ERROR)
    from pydrake.systems.framework import DiagramBuilder

    from drake_topt.robot import Robot, bundled_model_path

    cases = {
        "m16ib.urdf (bundled)": bundled_model_path("m16ib"),
        "acme_arm.urdf (package://, .stl)": FIXTURES / "acme_arm_description/urdf/acme_arm.urdf",
        "acme_arm.urdf.xacro": FIXTURES / "acme_arm_description/urdf/acme_arm.urdf.xacro",
        "sdf_arm.sdf": FIXTURES / "sdf_arm/sdf_arm.sdf",
        "mjcf_arm.xml": FIXTURES / "mjcf_arm/mjcf_arm.xml",
        "scene.dmd.yaml": FIXTURES / "scene.dmd.yaml",
    }
    print(f"{'model':36s} {'load [ms]':>10s} {'+overrides':>11s} {'make_plant+SG':>14s}")
    for label, path in cases.items():
        load = _best(lambda: Robot.from_file(path, package_map=PACKAGES), args.repeats)
        robot = Robot.from_file(path, package_map=PACKAGES)
        n = robot.num_joints
        over = _best(lambda: Robot.from_file(path, package_map=PACKAGES, rotor_inertia=[1e-4] * n,
                                             gear_ratio=[50.0] * n), args.repeats)
        scene = _best(lambda: robot.make_plant(DiagramBuilder()), args.repeats)
        print(f"{label:36s} {load * 1e3:10.1f} {over * 1e3:11.1f} {scene * 1e3:14.1f}", flush=True)


if __name__ == "__main__":
    main()
