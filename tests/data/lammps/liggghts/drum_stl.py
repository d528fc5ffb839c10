"""Write drum.stl for the LIGGGHTS fixture: a closed drum (radius R, axis y from 0 to W, n
facets round, two end caps) as ASCII STL. Usage: python3 drum_stl.py R W n."""

import math
import sys

R, W, n = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])


def facet(f, a, b, c):
    f.write("facet normal 0 0 0\n outer loop\n")
    for p in (a, b, c):
        f.write(f"  vertex {p[0]!r} {p[1]!r} {p[2]!r}\n")
    f.write(" endloop\nendfacet\n")


with open("drum.stl", "w") as f:
    f.write("solid drum\n")
    pts = [(R * math.cos(2 * math.pi * k / n), R * math.sin(2 * math.pi * k / n)) for k in range(n)]
    for k in range(n):
        (x0, z0), (x1, z1) = pts[k], pts[(k + 1) % n]
        facet(f, (x0, 0.0, z0), (x1, 0.0, z1), (x1, W, z1))
        facet(f, (x0, 0.0, z0), (x1, W, z1), (x0, W, z0))
        facet(f, (0.0, 0.0, 0.0), (x1, 0.0, z1), (x0, 0.0, z0))
        facet(f, (0.0, W, 0.0), (x0, W, z0), (x1, W, z1))
    f.write("endsolid drum\n")
