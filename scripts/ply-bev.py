#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
# Bird's-eye view PNG of a binary little-endian PLY point map (snow_odometry --map), coloured by
# the highest point per pixel (blue ground -> yellow roofs). Standard library only.
# Usage: scripts/ply-bev.py MAP.ply OUT.png [PIXEL_M=0.25]
import sys, struct, zlib, array
path, out = sys.argv[1], sys.argv[2]
res = float(sys.argv[3]) if len(sys.argv) > 3 else 0.25
data = open(path, 'rb').read()
end = data.index(b'end_header\n') + len(b'end_header\n')
hdr = data[:end].decode()
n = int([l for l in hdr.splitlines() if l.startswith('element vertex')][0].split()[2])
props = sum(1 for l in hdr.splitlines() if l.startswith('property'))
a = array.array('f'); a.frombytes(data[end:end + 4 * props * n])
xs = a[0::props]; ys = a[1::props]; zs = a[2::props]
x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
W = int((x1 - x0) / res) + 1; H = int((y1 - y0) / res) + 1
zmax = [-1e9] * (W * H)
for x, y, z in zip(xs, ys, zs):
    i = int((x - x0) / res); j = int((y1 - y) / res)
    k = j * W + i
    if z > zmax[k]: zmax[k] = z
def colour(z):
    if z < -1e8: return (0, 0, 0)
    t = max(0.0, min(1.0, (z + 2.5) / 8.0))  # ground (~-1.7 m) dark blue -> roofs yellow
    return (int(255 * t), int(255 * (0.3 + 0.7 * t) if t > 0 else 60), int(255 * (1 - t)))
raw = bytearray()
for j in range(H):
    raw.append(0)
    for i in range(W):
        raw.extend(colour(zmax[j * W + i]))
def chunk(t, d): return struct.pack('>I', len(d)) + t + d + struct.pack('>I', zlib.crc32(t + d) & 0xffffffff)
png = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 2, 0, 0, 0)) + chunk(b'IDAT', zlib.compress(bytes(raw), 9)) + chunk(b'IEND', b'')
open(out, 'wb').write(png)
print(n, 'points', W, 'x', H, 'px', 'x', x0, x1, 'y', y0, y1)
