#!/usr/bin/env python3
"""TRAC-IK anchor for `vlamotor bench ik`, on the same targets and the same seed.

    cargo run --release -- bench ik --n 10000 --seed 1 --write-problems /tmp/ik_10k.json
    pip install pytracik numpy
    python3 benches/anchors_ik.py /tmp/ik_10k.json [--timeout 0.005]

Loads assets/panda.urdf (collision elements stripped: urdfdom before URDF 1.2 rejects
<capsule>), solves every {"position", "quaternion"} target from the Panda's ready pose with
TRAC-IK (Speed mode, epsilon 1e-5, 5 ms timeout as in its own benchmark), checks each answer
with TRAC-IK's FK against vlamotor's tolerances (1e-4 m, 1e-3 rad) and prints the same
summary fields as `vlamotor bench ik --format json`. Times include the Python call overhead
(about a microsecond).
"""

import argparse
import json
import math
import re
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pytracik

READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]


def urdf_for_kdl(path: Path) -> str:
    text = path.read_text()
    text = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    return text.replace(' version="1.2"', "")


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    c = (np.trace(r_a.T @ r_b) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def quat_to_matrix(qx, qy, qz, qw) -> np.ndarray:
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("problems", type=Path)
    parser.add_argument("--urdf", type=Path, default=Path(__file__).resolve().parent.parent / "assets" / "panda.urdf")
    parser.add_argument("--timeout", type=float, default=0.005)
    parser.add_argument("--epsilon", type=float, default=1e-5)
    args = parser.parse_args()

    targets = json.loads(args.problems.read_text())
    solver = pytracik.TRAC_IK("panda_link0", "panda_hand_tcp", urdf_for_kdl(args.urdf),
                              args.timeout, args.epsilon, pytracik.SolveType.Speed)
    seed = np.array(READY)
    times, solved, failures = [], 0, []
    for i, t in enumerate(targets):
        x, y, z = t["position"]
        qx, qy, qz, qw = t["quaternion"]
        start = time.perf_counter()
        r = pytracik.ik(solver, seed, x, y, z, qx, qy, qz, qw)
        times.append((time.perf_counter() - start) * 1e6)
        ok = r[0] >= 0
        if ok:
            h = pytracik.fk(solver, np.array(r[1:]))
            pos_err = float(np.linalg.norm(h[:3, 3] - np.array([x, y, z])))
            rot_err = rotation_angle(h[:3, :3], quat_to_matrix(qx, qy, qz, qw))
            ok = pos_err <= 1e-4 and rot_err <= 1e-3
        if ok:
            solved += 1
        elif len(failures) < 20:
            failures.append([i, "no solution within tolerance"])
    n = len(times)
    times_sorted = sorted(times)
    print(json.dumps({
        "anchor": "TRAC-IK (pytracik, Speed, %.0f ms timeout)" % (args.timeout * 1e3),
        "n": n,
        "solved": solved,
        "success_rate": solved / n if n else 0.0,
        "mean_us": statistics.fmean(times) if n else 0.0,
        "median_us": statistics.median(times) if n else 0.0,
        "p99_us": times_sorted[int(round((n - 1) * 0.99))] if n else 0.0,
        "failures": failures,
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
