#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
"""How far a snow_run 4DSG window's objects are from the ground truth (docs/benchmarks.md,
"SLAM (loop preset)": the window after a loop closure).

For every observation in OUT/4dsg.json, the object's points are its points in the run's
OUT/labels/NNNNNN.label. The ground-truth centroid is that of the instance most of them belong
to (SEQUENCE/gt/labels, at least half of the points; other observations are skipped), its points
placed with the ground-truth pose (SEQUENCE/gt/poses_kitti.txt); the run's world frame is mapped
onto the ground truth's through frame 0. Prints the mean distance of the observations' centroids
to those, and the largest distance between an observation's centroid and the centroid of its
points placed with the run's final poses (OUT/poses_kitti.txt): ~0 when the window follows the
poses. Needs a native sequence with "xyzitr" clouds (snow_synth) and a run over all its frames.

Usage: scripts/window-gt-error.py SEQUENCE OUT
"""
import json
import struct
import sys


def read_poses(path):
    out = []
    with open(path) as f:
        for line in f:
            v = [float(x) for x in line.split()]
            out.append([v[0:4], v[4:8], v[8:12], [0.0, 0.0, 0.0, 1.0]])
    return out


def mul(a, b):
    return [[sum(a[r][k] * b[k][c] for k in range(4)) for c in range(4)] for r in range(4)]


def inverse(t):
    rt = [[t[c][r] for c in range(3)] for r in range(3)]
    p = [-sum(rt[r][k] * t[k][3] for k in range(3)) for r in range(3)]
    return [rt[0] + [p[0]], rt[1] + [p[1]], rt[2] + [p[2]], [0.0, 0.0, 0.0, 1.0]]


def apply(t, p):
    return [t[r][0] * p[0] + t[r][1] * p[1] + t[r][2] * p[2] + t[r][3] for r in range(3)]


def read_u32(path):
    with open(path, "rb") as f:
        data = f.read()
    return struct.unpack(f"<{len(data) // 4}I", data)


def read_xyz(path):
    with open(path, "rb") as f:
        data = f.read()
    n = len(data) // 24  # xyzitr: six float32 per point
    vals = struct.unpack(f"<{6 * n}f", data)
    return [vals[6 * i:6 * i + 3] for i in range(n)]


def mean_world(points, indices, t):
    s = [0.0, 0.0, 0.0]
    for i in indices:
        q = apply(t, points[i])
        s = [s[k] + q[k] for k in range(3)]
    return [x / len(indices) for x in s]


def dist(a, b):
    return sum((a[k] - b[k]) ** 2 for k in range(3)) ** 0.5


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    seq, run = sys.argv[1], sys.argv[2]
    gt_poses, run_poses = read_poses(f"{seq}/gt/poses_kitti.txt"), read_poses(f"{run}/poses_kitti.txt")
    gt_from_run = mul(gt_poses[0], inverse(run_poses[0]))
    with open(f"{run}/4dsg.json") as f:
        graph = json.load(f)
    frames = sorted({o["frame"] for ob in graph["objects"] for o in ob["observations"]})
    error, consistency, matched, total = 0.0, 0.0, 0, 0
    for frame in frames:
        points = read_xyz(f"{seq}/lidar/{frame:06d}.bin")
        gt_labels = read_u32(f"{seq}/gt/labels/{frame:06d}.label")
        run_labels = read_u32(f"{run}/labels/{frame:06d}.label")
        for ob in graph["objects"]:
            for o in ob["observations"]:
                if o["frame"] != frame:
                    continue
                total += 1
                mine = [i for i, label in enumerate(run_labels) if label >> 16 == ob["id"]]
                c_run = o["centroid_world_m"]
                consistency = max(consistency, dist(c_run, mean_world(points, mine, run_poses[frame])))
                votes = {}
                for i in mine:
                    if gt_labels[i] >> 16:
                        votes[gt_labels[i] >> 16] = votes.get(gt_labels[i] >> 16, 0) + 1
                if not votes:
                    continue
                instance, count = max(votes.items(), key=lambda kv: (kv[1], -kv[0]))
                if 2 * count < len(mine):
                    continue
                theirs = [i for i, label in enumerate(gt_labels) if label >> 16 == instance]
                error += dist(apply(gt_from_run, c_run), mean_world(points, theirs, gt_poses[frame]))
                matched += 1
    print(f"{run}: window frames {frames[0]}..{frames[-1]}, {total} observations, {matched} on ground-truth "
          f"instances: mean centroid error {error / max(matched, 1):.3f} m; largest distance to the "
          f"centroid under the final poses {consistency:.3g} m")


if __name__ == "__main__":
    main()
