#!/usr/bin/env python3
"""OMPL RRT-Connect anchor for `vlamotor bench plan`, on the same problems and the same capsules.

    pip install ompl numpy            # ompl 2.0.1 (nanobind bindings), cp311 wheel
    python3 benches/anchors_plan.py benches/problems/tabletop_plan.json [--margin 0] [--timeout 1]
    benches/compare_plan.sh           # both planners, side by side

What it does, per problem:
- Robot: Panda FK in numpy from the joint origins, axes and limits of assets/panda.urdf (parsed
  here; checked against vlamotor's FK: the TCP is at (0.3069, 0, 0.4869) m at the ready pose),
  and the collision elements of the same URDF: 11 capsules on the arm and hand, 4 boxes on
  the fingers (gripper open, 0.08 m, as vlamotor's default). This is vlamotor's model; it
  drops the published model's second hand capsule for the finger boxes, and so does this script.
- Scene: the table (box under `top_z`, defaults centre [0.35, 0], size [1.3, 1.6], top 0,
  thickness 0.05), boxes (yawed), upright cylinders, spheres, containers (floor + 4 walls),
  every object an obstacle, `robot.base` subtracted, as in src/motion/scene.rs.
- Checker (arm vs scene and self-collision), contact when a distance is below `--margin`
  (vlamotor's `bench plan` default is 0 m; the problems were generated with 0.01 m of
  clearance at start and goal; benches/compare_plan.sh runs both at 0.01 m, because at 0
  vlamotor reports overlapping box-box and box-cylinder pairs, i.e. a finger box inside an
  obstacle, as distance 0, which is not below a margin of 0, while this checker's signed
  distances are negative there):
  capsule-box and capsule-cylinder: the signed distance of the box or cylinder is convex
  along the capsule's segment, so its minimum is found by 9 samples and 3 rounds of 5 points
  that halve the bracket around the best one (last spacing 1/64 of the segment, 4.4 mm on the
  longest capsule; where the distance is smooth the error of the minimum is far smaller);
  capsule-sphere and capsule-capsule are closed-form; a finger box is 27 points (corners,
  edge and face centres, centre) against the obstacle's signed distance, which can miss an
  obstacle corner poking between those points by up to half their spacing (5-9 mm).
  Self pairs follow vlamotor's rules: no pair within a body or one or two joints apart (the
  hand and link7 are one body, fingers hang from it), no finger-finger pair, no pair that
  overlaps in >= 95 % of 256 sampled configurations; a link that touches an obstacle in every
  one of 32 sampled configurations (the base on the table) is not checked against it.
- Pose goals: vlamotor solves IK inside its timed query (analytic, up to 8 collision-free
  solutions nearest the start, all roots of the goal tree). Here a damped-least-squares IK in
  numpy (seeds: the start, then random configurations) collects up to `--goals` distinct
  collision-free solutions nearest the start, untimed (reported as `ik_mean_us`), and they
  become an OMPL GoalStates.
- Planning: RealVectorStateSpace(7) with the URDF limits, RRTConnect (OMPL's default range,
  0.2 x the space's extent, unless `--range`), motion checks every `--resolution` radians of
  Euclidean joint distance (0.02, so no joint moves more than vlamotor's 0.02 rad between
  checks; vlamotor measures the largest joint change, so this checks diagonal motions up to
  sqrt(7) times more densely), solve with a `--timeout` of 1 s, then simplifySolution() with
  no time limit (OMPL's simplifyMax: vertex reduction, shortcuts, B-spline smoothing), or with
  `--simplify shortcut` one PathSimplifier.reduceVertices (random shortcuts, nearer vlamotor's
  40 shortcut attempts). The time per problem is solve + simplify, measured around the two
  calls; failures count their time, as in vlamotor.
- Validation: every simplified path is re-checked with the same checker at a quarter of the
  resolution in the largest joint change (0.005 rad), and its end must reach the pose goal
  (1e-4 m, 1e-3 rad).

Prints the same summary fields as `vlamotor bench plan --format json` (n, solved,
success_rate, mean_us, median_us, p99_us, valid_paths, failures) plus the IK, checker and
simplification figures.
"""

import argparse
import json
import math
import statistics
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
GRIPPER_WIDTH = 0.08
ROOT = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------- kinematics

def rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def origin_matrix(el):
    t = np.eye(4)
    if el is not None:
        xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
        t[:3, :3] = rpy_matrix(*rpy)
        t[:3, 3] = xyz
    return t


class Panda:
    """The chain panda_link0 -> panda_hand_tcp and the finger links, with their collision shapes."""

    def __init__(self, urdf: Path, base="panda_link0", tip="panda_hand_tcp"):
        root = ET.parse(urdf).getroot()
        joints = {}
        for j in root.findall("joint"):
            lim = j.find("limit")
            joints[j.find("child").get("link")] = {
                "name": j.get("name"), "type": j.get("type"),
                "parent": j.find("parent").get("link"),
                "origin": origin_matrix(j.find("origin")),
                "axis": np.array([float(v) for v in (j.find("axis").get("xyz") if j.find("axis") is not None else "1 0 0").split()]),
                "limits": (float(lim.get("lower", 0)), float(lim.get("upper", 0))) if lim is not None else None,
            }
        # The serial chain, tip first, then reversed.
        chain, link = [], tip
        while link != base:
            chain.append(link)
            link = joints[link]["parent"]
        chain.reverse()
        # Frames: 0 = base, k = after the k-th moving joint; fixed joints fold into the frame
        # of their parent (link -> (frame, offset)). Fingers are side frames of the hand.
        self.placement = {base: (0, np.eye(4))}
        self.joint_origins, self.axes, self.limits = [], [], []
        pending = np.eye(4)
        for link in chain:
            j = joints[link]
            pf, poff = self.placement[j["parent"]]
            if j["type"] == "fixed":
                self.placement[link] = (pf, poff @ j["origin"])
                continue
            self.joint_origins.append(poff @ j["origin"])  # in frame pf == len(axes)
            self.axes.append(j["axis"] / np.linalg.norm(j["axis"]))
            self.limits.append(j["limits"])
            self.placement[link] = (len(self.axes), np.eye(4))
        self.dof = len(self.axes)
        self.tip_frame, self.tip_offset = self.placement[tip]
        self.lower = np.array([l[0] for l in self.limits])
        self.upper = np.array([l[1] for l in self.limits])
        # Side frames: prismatic joints hanging off a chain link (the fingers).
        self.sides = []  # (child link, parent frame, origin in that frame, axis, lo, hi)
        for child, j in joints.items():
            if child in self.placement or j["parent"] not in self.placement:
                continue
            pf, poff = self.placement[j["parent"]]
            lo, hi = j["limits"] if j["limits"] else (0.0, 0.0)
            self.placement[child] = (self.dof + 1 + len(self.sides), np.eye(4))
            self.sides.append((child, pf, poff @ j["origin"], j["axis"] if j["type"] == "prismatic" else np.zeros(3), lo, hi))
        self.frame_parent = [None] + list(range(self.dof)) + [s[1] for s in self.sides]
        self.nframes = 1 + self.dof + len(self.sides)
        self._axis_k = [self._skew(a) for a in self.axes]
        self._z_axis = [bool(np.allclose(a, [0, 0, 1])) for a in self.axes]
        self._eye = np.eye(4)
        self._side_cache = {}
        self._buf = np.zeros((self.nframes, 4, 4))
        self._buf[0] = np.eye(4)
        # O @ Rz(q) = A + cos(q) B + sin(q) C for joints about z.
        self._rz_a, self._rz_b, self._rz_c = [], [], []
        for o in self.joint_origins:
            a_, b_, c_ = o.copy(), np.zeros((4, 4)), np.zeros((4, 4))
            a_[:, :2] = 0
            b_[:, 0], b_[:, 1] = o[:, 0], o[:, 1]
            c_[:, 0], c_[:, 1] = o[:, 1], -o[:, 0]
            self._rz_a.append(a_); self._rz_b.append(b_); self._rz_c.append(c_)

        # Collision shapes, each placed in its frame.
        caps, boxes = [], []
        for l in root.findall("link"):
            name = l.get("name")
            if name not in self.placement:
                continue
            frame, off = self.placement[name]
            for c in l.findall("collision"):
                t = off @ origin_matrix(c.find("origin"))
                g = c.find("geometry")
                if g.find("capsule") is not None:
                    cap = g.find("capsule")
                    r, length = float(cap.get("radius")), float(cap.get("length"))
                    a = t @ np.array([0, 0, -length / 2, 1.0])
                    b = t @ np.array([0, 0, length / 2, 1.0])
                    caps.append((name, frame, a[:3], b[:3], r))
                elif g.find("sphere") is not None:
                    r = float(g.find("sphere").get("radius"))
                    caps.append((name, frame, t[:3, 3].copy(), t[:3, 3].copy(), r))
                elif g.find("box") is not None:
                    size = np.array([float(v) for v in g.find("box").get("size").split()])
                    boxes.append((name, frame, t, size / 2))
                else:
                    raise SystemExit(f"{urdf}: link {name}: only capsules, spheres and boxes are supported")
        self.cap_names = [c[0] for c in caps]
        self.cap_frame = np.array([c[1] for c in caps])
        self.cap_a = np.array([c[2] for c in caps])
        self.cap_b = np.array([c[3] for c in caps])
        self.cap_r = np.array([c[4] for c in caps])
        self.box_names = [b[0] for b in boxes]
        self.box_frame = np.array([b[1] for b in boxes])
        # 27 points per box: the 3x3x3 grid over the box (corners, edge and face centres, centre).
        g = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], float)
        self.box_pts = np.array([[(b[2] @ np.append(g_ * b[3], 1.0))[:3] for g_ in g] for b in boxes])  # (nb,27,3)
        self.box_center = np.array([b[2][:3, 3] for b in boxes])
        self.box_radius = np.array([np.linalg.norm(b[3]) for b in boxes])
        self.nprims = len(caps) + len(boxes)
        nc, nb = len(caps), len(boxes)
        # Every geometry point (capsule ends, box points, box centres) with its frame, placed by one einsum.
        self.all_pts = np.concatenate([self.cap_a, self.cap_b, self.box_pts.reshape(-1, 3), self.box_center])
        self.all_pts = np.hstack([self.all_pts, np.ones((len(self.all_pts), 1))])
        self.all_frame = np.concatenate([self.cap_frame, self.cap_frame, np.repeat(self.box_frame, 27), self.box_frame])
        self.cap_bound = np.linalg.norm(self.cap_b - self.cap_a, axis=1) / 2 + self.cap_r
        self.prim_bound = np.concatenate([self.cap_bound, self.box_radius])
        self._slices = (nc, 2 * nc, 2 * nc + 27 * nb)
        # The same points grouped by frame, padded, for one batched matmul.
        self.geom_frames = np.array(sorted(set(self.all_frame.tolist())))
        width = max(int((self.all_frame == f).sum()) for f in self.geom_frames)
        self.grouped = np.zeros((len(self.geom_frames), 4, width))
        flat = np.empty(len(self.all_pts), int)
        for g, f in enumerate(self.geom_frames):
            idx = np.nonzero(self.all_frame == f)[0]
            self.grouped[g, :, :len(idx)] = self.all_pts[idx].T
            flat[idx] = g * width + np.arange(len(idx))
        self.flat = flat
        self.prim_frame = np.concatenate([self.cap_frame, self.box_frame])
        self.prim_names = self.cap_names + self.box_names

    @staticmethod
    def _skew(a):
        return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])

    def frames(self, q, width=GRIPPER_WIDTH):
        """World pose (4x4) of every frame: base, one per joint, one per side link."""
        out = [self._eye]
        t = self._eye
        for i in range(self.dof):
            s, c = math.sin(q[i]), math.cos(q[i])
            if self._z_axis[i]:
                m = np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
            else:
                k = self._axis_k[i]
                m = np.eye(4)
                m[:3, :3] += s * k + (1 - c) * (k @ k)
            t = t @ self.joint_origins[i] @ m
            out.append(t)
        for (_, pf, origin, axis, lo, hi) in self.sides:
            key = (pf, id(origin), width)
            m = self._side_cache.get(key)
            if m is None:
                m = np.eye(4)
                m[:3, 3] = axis * min(max(width / 2, lo), hi)
                m = self._side_cache[key] = origin @ m
            out.append(out[pf] @ m)
        return out

    def frames_array(self, q, width=GRIPPER_WIDTH):
        """frames() into one (frames, 4, 4) array, for the collision checker's hot path."""
        buf = self._buf
        for i in range(self.dof):
            s, c = math.sin(q[i]), math.cos(q[i])
            if self._z_axis[i]:
                m = self._rz_a[i] + c * self._rz_b[i] + s * self._rz_c[i]
            else:
                k = self._axis_k[i]
                m = np.eye(4)
                m[:3, :3] += s * k + (1 - c) * (k @ k)
                m = self.joint_origins[i] @ m
            np.matmul(buf[i], m, out=buf[i + 1])
        for n, (_, pf, origin, axis, lo, hi) in enumerate(self.sides):
            key = (pf, id(origin), width)
            m = self._side_cache.get(key)
            if m is None:
                m = np.eye(4)
                m[:3, 3] = axis * min(max(width / 2, lo), hi)
                m = self._side_cache[key] = origin @ m
            np.matmul(buf[pf], m, out=buf[self.dof + 1 + n])
        return buf

    def tcp(self, q):
        return self.frames(q)[self.tip_frame] @ self.tip_offset

    def jacobian(self, q):
        f = self.frames(q)
        tip = f[self.tip_frame] @ self.tip_offset
        j = np.zeros((6, self.dof))
        for i in range(self.dof):
            # Joint i turns frame i+1 about its own axis, at its origin.
            z = f[i + 1][:3, :3] @ self.axes[i]
            j[:3, i] = np.cross(z, tip[:3, 3] - f[i + 1][:3, 3])
            j[3:, i] = z
        return tip, j


def rotvec(r):
    """Rotation vector (axis * angle) of the rotation matrix r."""
    c = max(-1.0, min(1.0, (np.trace(r) - 1) / 2))
    angle = math.acos(c)
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return v / 2
    if math.pi - angle < 1e-6:
        # Near pi: the axis from the diagonal.
        axis = np.sqrt(np.maximum((np.diag(r) + 1) / 2, 0))
        k = int(np.argmax(axis))
        axis[(k + 1) % 3] = math.copysign(axis[(k + 1) % 3], r[k, (k + 1) % 3] + r[(k + 1) % 3, k])
        axis[(k + 2) % 3] = math.copysign(axis[(k + 2) % 3], r[k, (k + 2) % 3] + r[(k + 2) % 3, k])
        return axis / np.linalg.norm(axis) * angle
    return v * (angle / (2 * math.sin(angle)))


def quat_to_matrix(qx, qy, qz, qw):
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ])


def pose_error(robot, q, target):
    t = robot.tcp(q)
    return float(np.linalg.norm(target[:3, 3] - t[:3, 3])), float(np.linalg.norm(rotvec(target[:3, :3] @ t[:3, :3].T)))


def dls_ik(robot, target, seed, iters=100, damping=0.05):
    """Damped least squares on the TCP pose; returns q within limits or None."""
    q = np.clip(np.array(seed, float), robot.lower, robot.upper)
    for _ in range(iters):
        tip, j = robot.jacobian(q)
        e = np.concatenate([target[:3, 3] - tip[:3, 3], rotvec(target[:3, :3] @ tip[:3, :3].T)])
        if np.linalg.norm(e[:3]) < 1e-6 and np.linalg.norm(e[3:]) < 1e-5:
            return q
        dq = j.T @ np.linalg.solve(j @ j.T + damping ** 2 * np.eye(6), e)
        n = np.abs(dq).max()
        if n > 0.3:
            dq *= 0.3 / n
        q = np.clip(q + dq, robot.lower, robot.upper)
    pe, re = pose_error(robot, q, target)
    return q if pe <= 1e-5 and re <= 1e-4 else None


# ------------------------------------------------------------------------------ geometry

def _norm(v):
    return np.sqrt((v * v).sum(-1))


def sdf_box(p, half):
    """Signed distance of points p (..., 3) in box coordinates to the box of half sizes half (..., 3)."""
    d = np.abs(p) - half
    return _norm(np.maximum(d, 0.0)) + np.minimum(d.max(axis=-1), 0.0)


def sdf_cylinder(p, radius, hh):
    """Signed distance of points p in cylinder coordinates (axis z) to the cylinder."""
    d = np.stack([np.hypot(p[..., 0], p[..., 1]) - radius, np.abs(p[..., 2]) - hh], axis=-1)
    return _norm(np.maximum(d, 0.0)) + np.minimum(d.max(axis=-1), 0.0)


def point_segment(p, a, b):
    """Distance of points p (..., 3) to segments a-b (..., 3)."""
    ab = b - a
    denom = np.maximum((ab * ab).sum(-1), 1e-18)
    t = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    return _norm(a + t[..., None] * ab - p)


def segment_segment(p1, q1, p2, q2):
    """Distances between segments p1-q1 and p2-q2 (arrays (n, 3), non-degenerate), Ericson's closest points."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.maximum((d1 * d1).sum(-1), 1e-18)
    e = np.maximum((d2 * d2).sum(-1), 1e-18)
    f, c, b = (d2 * r).sum(-1), (d1 * r).sum(-1), (d1 * d2).sum(-1)
    denom = a * e - b * b
    ok = denom > 1e-14
    s = np.where(ok, np.clip((b * f - c * e) / np.where(ok, denom, 1.0), 0, 1), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    return _norm(p1 + d1 * s[:, None] - p2 - d2 * t[:, None])


_T0 = np.linspace(0.0, 1.0, 9)
_U = np.linspace(0.0, 1.0, 5)


def segment_min(f, a, b):
    """min over t in [0, 1] of the convex f(a + t (b - a)) for n segments (a, b: (n, 3)); f maps (n, m, 3) -> (n, m)."""
    d = b - a
    ts = np.broadcast_to(_T0, (len(a), 9))
    vals = f(a[:, None, :] + ts[..., None] * d[:, None, :])
    k = vals.argmin(axis=1)
    step = 1.0 / 8
    lo = np.clip(_T0[k] - step, 0, 1)
    hi = np.clip(_T0[k] + step, 0, 1)
    best = vals[np.arange(len(a)), k]
    for _ in range(3):
        ts = lo[:, None] + (hi - lo)[:, None] * _U
        vals = f(a[:, None, :] + ts[..., None] * d[:, None, :])
        k = vals.argmin(axis=1)
        best = np.minimum(best, vals[np.arange(len(a)), k])
        w = (hi - lo) / 4
        mid = ts[np.arange(len(a)), k]
        lo, hi = np.maximum(mid - w, lo), np.minimum(mid + w, hi)
    return best


# ------------------------------------------------------------------------------ the world

_SELF_PAIRS = {}

class World:
    """The robot's capsules and finger boxes against one scene's obstacles, with a margin."""

    def __init__(self, robot: Panda, scene: dict, margin: float):
        self.robot, self.margin = robot, margin
        base = np.array(scene.get("robot", {}).get("base", [0.0, 0.0, 0.0]))
        boxes, cyls, sphs = [], [], []   # (owner id, centre, rotation, half) / (id, c, r, hh) / (id, c, r)
        t = scene.get("table", {})
        tc, ts = t.get("center", [0.35, 0.0]), t.get("size", [1.3, 1.6])
        top, th = t.get("top_z", 0.0), t.get("thickness", 0.05)
        boxes.append(("table", np.array([tc[0], tc[1], top - th / 2]) - base, np.eye(3), np.array([ts[0] / 2, ts[1] / 2, th / 2])))
        for o in scene.get("objects", []):
            c = np.array(o["pose"]["position"], float) - base
            yaw = o["pose"].get("yaw", 0.0)
            rot = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
            (kind, s), = o["shape"].items()
            if kind == "box":
                boxes.append((o["id"], c, rot, np.array(s["size"], float) / 2))
            elif kind == "cylinder":
                cyls.append((o["id"], c, s["radius"], s["height"] / 2))
            elif kind == "sphere":
                sphs.append((o["id"], c, s["radius"]))
            elif kind == "container":
                h = np.array(s["size"], float) / 2
                w = min(s["wall"], h[0], h[1], 2 * h[2])
                for off, half in [((0, 0, -h[2] + w / 2), (h[0], h[1], w / 2)),
                                  ((h[0] - w / 2, 0, 0), (w / 2, h[1], h[2])), ((-h[0] + w / 2, 0, 0), (w / 2, h[1], h[2])),
                                  ((0, h[1] - w / 2, 0), (h[0], w / 2, h[2])), ((0, -h[1] + w / 2, 0), (h[0], w / 2, h[2]))]:
                    boxes.append((o["id"], c + rot @ np.array(off), rot, np.array(half)))
            else:
                raise SystemExit(f"unknown shape {kind}")
        # Obstacle primitives: 0 box, 1 cylinder, 2 sphere.
        self.obs = boxes + cyls + sphs
        self.obs_kind = np.array([0] * len(boxes) + [1] * len(cyls) + [2] * len(sphs))
        self.obs_center = np.array([o[1] for o in self.obs])
        self.obs_radius = np.array([np.linalg.norm(o[3]) for o in boxes] + [math.hypot(o[2], o[3]) for o in cyls] + [o[2] for o in sphs])
        self.box_rot = np.array([o[2] for o in boxes]).reshape(-1, 3, 3)
        self.box_half = np.array([o[3] for o in boxes]).reshape(-1, 3)
        self.nbox, self.ncyl = len(boxes), len(cyls)
        self.cyl_r = np.array([o[2] for o in cyls])
        self.cyl_hh = np.array([o[3] for o in cyls])
        self.sph_r = np.array([o[2] for o in sphs])
        nc = len(robot.cap_r)
        self.ncap = nc
        self.checks = 0
        # Deterministic samples for the "always in contact" rules.
        rng = np.random.default_rng(0xC0111DE)
        samples = [np.array(READY)] + [rng.uniform(robot.lower, robot.upper) for _ in range(255)]
        # Mounting contacts (vlamotor's rule): a robot primitive is never checked against an
        # object when, in each of the first 32 samples, some part of the object is within the margin.
        ids = [o[0] for o in self.obs]
        groups = [[k for k in range(len(ids)) if ids[k] == ids[i]] for i in range(len(ids))]
        mounted = np.ones((robot.nprims, len(self.obs)), bool)
        for q in samples[:32]:
            near = self.obstacle_distances(q) < margin
            mounted &= np.stack([near[:, g].any(axis=1) for g in groups], axis=1)
        self.mounted = mounted
        # Primitives on the base frame never move: those clear of an obstacle stay clear.
        static = (robot.prim_frame == 0)[:, None]
        self.active = ~mounted & ~(static & (self.obstacle_distances(samples[0]) >= margin))
        key = id(robot)
        if key not in _SELF_PAIRS:
            _SELF_PAIRS[key] = robot_self_pairs(robot, samples)
        self.self_pairs = _SELF_PAIRS[key]
        self.sp_i = np.array([p[0] for p in self.self_pairs], int)
        self.sp_j = np.array([p[1] for p in self.self_pairs], int)
        self.sp_reach = robot.prim_bound[self.sp_i] + robot.prim_bound[self.sp_j]

    # Robot primitives in the world.
    def placed(self, q):
        r = self.robot
        f = r.frames_array(q)[r.geom_frames, :3, :]
        p = np.matmul(f, r.grouped).transpose(0, 2, 1).reshape(-1, 3)[r.flat]
        i1, i2, i3 = r._slices
        a, b = p[:i1], p[i1:i2]
        pts = p[i2:i3].reshape(-1, 27, 3)
        centers = np.concatenate([(a + b) * 0.5, p[i3:]])
        return a, b, pts, centers, r.prim_bound

    def gaps(self, centers, radii):
        """Lower bounds of the distances of the robot primitives to the obstacle primitives."""
        out = []
        if self.nbox:
            loc = np.einsum("nkj,kji->nki", centers[:, None, :] - self.obs_center[None, :self.nbox], self.box_rot)
            out.append(sdf_box(loc, self.box_half[None]))
        if self.ncyl:
            loc = centers[:, None, :] - self.obs_center[None, self.nbox:self.nbox + self.ncyl]
            out.append(sdf_cylinder(loc, self.cyl_r[None], self.cyl_hh[None]))
        if len(self.sph_r):
            out.append(_norm(centers[:, None, :] - self.obs_center[None, self.nbox + self.ncyl:]) - self.sph_r[None])
        return np.concatenate(out, axis=1) - radii[:, None]

    def _pair_distances(self, ri, oi, a, b, pts):
        """Distances of robot prims ri to obstacle prims oi (index arrays of equal length)."""
        out = np.empty(len(ri))
        nc = self.ncap
        kind = self.obs_kind[oi]
        for k in (0, 1, 2):
            for is_cap in (True, False):
                sel = np.nonzero((kind == k) & ((ri < nc) == is_cap))[0]
                if len(sel) == 0:
                    continue
                o = oi[sel]
                c = self.obs_center[o]
                if k == 0:
                    rot, half = self.box_rot[o], self.box_half[o]
                    f = lambda p: sdf_box(np.einsum("nmj,nji->nmi", p - c[:, None, :], rot), half[:, None, :])
                elif k == 1:
                    ci = o - self.nbox
                    rr, hh = self.cyl_r[ci], self.cyl_hh[ci]
                    f = lambda p: sdf_cylinder(p - c[:, None, :], rr[:, None], hh[:, None])
                else:
                    si = o - self.nbox - self.ncyl
                    sr = self.sph_r[si]
                    f = None
                if is_cap:
                    rc = ri[sel]
                    if k == 2:
                        out[sel] = point_segment(c, a[rc], b[rc]) - sr - self.robot.cap_r[rc]
                    else:
                        out[sel] = segment_min(f, a[rc], b[rc]) - self.robot.cap_r[rc]
                else:
                    p = pts[ri[sel] - nc]
                    if k == 2:
                        out[sel] = (np.linalg.norm(p - c[:, None, :], axis=-1) - sr[:, None]).min(axis=1)
                    else:
                        out[sel] = f(p).min(axis=1)
        return out

    def obstacle_distances(self, q):
        a, b, pts, _, _ = self.placed(q)
        n, m = self.robot.nprims, len(self.obs)
        ri, oi = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
        return self._pair_distances(ri.ravel(), oi.ravel(), a, b, pts).reshape(n, m)

    def is_free(self, q):
        self.checks += 1
        a, b, pts, centers, radii = self.placed(q)
        m = self.margin
        # Obstacles: bounding spheres first.
        ri, oi = np.nonzero((self.gaps(centers, radii) < m) & self.active)
        if len(ri) and (self._pair_distances(ri, oi, a, b, pts) < m).any():
            return False
        # Self pairs.
        i, j = self.sp_i, self.sp_j
        near = _norm(centers[i] - centers[j]) < self.sp_reach + m
        if not near.any():
            return True
        return not (self_distances(self.robot, i[near], j[near], a, b, pts) < m).any()


def self_distances(robot, i, j, a, b, pts):
    nc = len(robot.cap_r)
    out = np.empty(len(i))
    cc = (i < nc) & (j < nc)
    if cc.any():
        ii, jj = i[cc], j[cc]
        out[cc] = segment_segment(a[ii], b[ii], a[jj], b[jj]) - robot.cap_r[ii] - robot.cap_r[jj]
    cb = ~cc
    if cb.any():
        # Capsule (lower index: capsules come first) against finger-box points.
        ii, jj = i[cb], j[cb]
        if (ii >= nc).any():
            raise SystemExit("box-box self pairs are not supported")
        p = pts[jj - nc]
        out[cb] = point_segment(p, a[ii][:, None, :], b[ii][:, None, :]).min(axis=1) - robot.cap_r[ii]
    return out


def robot_self_pairs(robot, samples):
    """vlamotor's self-collision pairs (src/motion/collision.rs)."""
    parent = robot.frame_parent
    has_geom = [bool((robot.prim_frame == f).any()) for f in range(robot.nframes)]

    def gparent(f):
        while parent[f] is not None:
            f = parent[f]
            if has_geom[f]:
                return f
        return None

    def near(x, y):
        p1 = gparent(x)
        return p1 == y or (p1 is not None and gparent(p1) == y)

    def side(f):
        return f > robot.dof

    cand = []
    for i in range(robot.nprims):
        for j in range(i + 1, robot.nprims):
            fi, fj = robot.prim_frame[i], robot.prim_frame[j]
            adjacent = fi == fj or near(fi, fj) or near(fj, fi) or (side(fi) and side(fj) and parent[fi] == parent[fj])
            if not adjacent:
                cand.append((i, j))
    ci = np.array([c[0] for c in cand])
    cj = np.array([c[1] for c in cand])
    world = World.__new__(World)
    world.robot = robot
    hits = np.zeros(len(cand), int)
    for q in samples:
        a, b, pts, _, _ = World.placed(world, q)
        hits += self_distances(robot, ci, cj, a, b, pts) < 0.0
    return [c for c, h in zip(cand, hits) if h < 0.95 * len(samples)]


# ------------------------------------------------------------------------------- planning

def edge_valid(world, a, b, resolution):
    """Check the straight edge a-b every `resolution` radians of the largest joint change."""
    n = max(1, math.ceil(np.abs(b - a).max() / resolution))
    return all(world.is_free(a + (b - a) * (k / n)) for k in range(n + 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("problems", type=Path)
    parser.add_argument("--urdf", type=Path, default=ROOT / "assets" / "panda.urdf")
    parser.add_argument("--margin", type=float, default=0.0, help="safety margin, metres (vlamotor bench plan's default: 0)")
    parser.add_argument("--timeout", type=float, default=1.0, help="solve time limit, seconds")
    parser.add_argument("--resolution", type=float, default=0.02, help="motion check step, radians (Euclidean)")
    parser.add_argument("--range", type=float, default=0.0, help="RRTConnect range, radians (0: OMPL's default)")
    parser.add_argument("--goals", type=int, default=8, help="IK solutions used as goal states")
    parser.add_argument("--simplify", choices=["max", "shortcut", "none"], default="max",
                        help="max: SimpleSetup.simplifySolution() (simplifyMax); shortcut: PathSimplifier.reduceVertices once (random shortcuts, like vlamotor's 40)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limit", type=int, default=0, help="only the first N problems")
    args = parser.parse_args()

    from ompl import base as ob, geometric as og, util as ou
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(args.seed)

    robot = Panda(args.urdf)
    fk_ready = robot.tcp(READY)[:3, 3]
    if np.abs(fk_ready - [0.3069, 0.0, 0.4869]).max() > 1e-4:
        raise SystemExit(f"FK check failed: TCP at the ready pose is {fk_ready}")

    problems = json.loads(args.problems.read_text())
    if args.limit:
        problems = problems[: args.limit]
    rng = np.random.default_rng(args.seed)
    times, solve_times, simplify_times, ik_times = [], [], [], []
    checks, check_time = 0, 0.0
    solved = valid = direct = 0
    failures = []
    self_pairs = []
    for idx, prob in enumerate(problems):
        scene = prob["scene"]
        if isinstance(scene, str):
            scene = json.loads((args.problems.parent / scene).read_text())
        world = World(robot, scene, args.margin)
        self_pairs = world.self_pairs
        start = np.array(prob["start"], float)
        if not world.is_free(start):
            failures.append([idx, "start in collision"]); times.append(0.0); continue
        goal = prob["goal"]
        t_ik = time.perf_counter()
        if isinstance(goal, list):
            target = None
            goals = [np.array(goal, float)] if world.is_free(np.array(goal, float)) else []
        else:
            target = np.eye(4)
            target[:3, :3] = quat_to_matrix(*goal["quaternion"])
            target[:3, 3] = goal["position"]
            goals = []
            for attempt in range(40):
                seed = start if attempt == 0 else rng.uniform(robot.lower, robot.upper)
                q = dls_ik(robot, target, seed)
                if q is None or any(np.abs(q - g).max() < 1e-2 for g in goals) or not world.is_free(q):
                    continue
                goals.append(q)
                if len(goals) >= args.goals:
                    break
            goals.sort(key=lambda g: float(np.linalg.norm(g - start)))
        ik_times.append((time.perf_counter() - t_ik) * 1e6)
        if not goals:
            failures.append([idx, "no collision-free IK solution for the goal"]); times.append(0.0); continue
        direct += edge_valid(world, start, goals[0], args.resolution)

        space = ob.RealVectorStateSpace(robot.dof)
        bounds = ob.RealVectorBounds(robot.dof)
        for i in range(robot.dof):
            bounds.setLow(i, float(robot.lower[i]))
            bounds.setHigh(i, float(robot.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        dof = robot.dof
        ss.setStateValidityChecker(lambda s: world.is_free(np.array([s[i] for i in range(dof)])))
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(args.resolution / space.getMaximumExtent())
        s0 = space.allocState()
        for i in range(dof):
            s0[i] = float(start[i])
        gs = ob.GoalStates(si)
        for g in goals:
            st = space.allocState()
            for i in range(dof):
                st[i] = float(g[i])
            gs.addState(st)
        ss.setStartState(s0)
        ss.setGoal(gs)
        planner = og.RRTConnect(si)
        if args.range > 0:
            planner.setRange(args.range)
        ss.setPlanner(planner)
        ss.setup()

        c0 = world.checks
        t0 = time.perf_counter()
        status = ss.solve(args.timeout)
        t1 = time.perf_counter()
        ok = ss.haveExactSolutionPath()
        path = None
        if ok and args.simplify == "max":
            ss.simplifySolution()
        elif ok and args.simplify == "shortcut":
            path = ss.getSolutionPath()
            ss.getPathSimplifier().reduceVertices(path)
        t2 = time.perf_counter()
        n_checks = world.checks - c0
        times.append((t2 - t0) * 1e6)
        solve_times.append((t1 - t0) * 1e6)
        simplify_times.append((t2 - t1) * 1e6)
        checks += n_checks
        check_time += t2 - t0
        if not ok:
            failures.append([idx, f"OMPL: {status}"])
            continue
        solved += 1
        path = path or ss.getSolutionPath()
        wps = [np.array([path.getState(k)[i] for i in range(dof)]) for k in range(path.getStateCount())]
        why = None
        if np.abs(wps[0] - start).max() > 1e-9:
            why = "path does not begin at the start"
        else:
            bad = [k for k in range(len(wps) - 1) if not edge_valid(world, wps[k], wps[k + 1], args.resolution / 4)]
            if bad:
                why = f"path invalid at segment {bad[0]} of {len(wps) - 1} under the finer check"
        if why is None and target is not None:
            pe, re = pose_error(robot, wps[-1], target)
            if pe > 1e-4 or re > 1e-3:
                why = f"path ends {pe:.2g} m, {re:.2g} rad from the goal pose"
        elif why is None and np.abs(wps[-1] - goals[0]).max() > 1e-9:
            why = "path does not end at the goal"
        if why is None:
            valid += 1
        else:
            failures.append([idx, why])

    n = len(times)
    ts = sorted(times)
    pick = lambda v, q: sorted(v)[int(round((len(v) - 1) * q))] if v else 0.0
    try:
        from importlib.metadata import version
        ompl_version = version("ompl")
    except Exception:
        ompl_version = "?"
    print(json.dumps({
        "anchor": "OMPL %s RRTConnect (Python numpy capsule checker, range %s, %g s timeout, simplify %s)"
                  % (ompl_version, args.range or "default", args.timeout, args.simplify),
        "n": n,
        "solved": solved,
        "success_rate": solved / n if n else 0.0,
        "mean_us": statistics.fmean(times) if n else 0.0,
        "median_us": pick(ts, 0.5),
        "p99_us": pick(ts, 0.99),
        "valid_paths": valid,
        "direct_edge_free": direct,
        "solve_median_us": pick(solve_times, 0.5),
        "simplify_median_us": pick(simplify_times, 0.5),
        "ik_mean_us": statistics.fmean(ik_times) if ik_times else 0.0,
        "checks_per_problem": checks / max(1, len(solve_times)),
        "us_per_check_in_planning": check_time * 1e6 / max(1, checks),
        "margin": args.margin,
        "self_pairs": len(self_pairs),
        "failures": failures[:20],
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
