#!/usr/bin/python3
"""Write test meshes of jars: a cylinder or a stadium (oval) with a given
number of segments per full turn, as binary STL, ASCII STL or OBJ, in mm.

The triangulation follows core/dem/surface.c (the analytic jar for frames):
the section outline is a convex polygon counter-clockwise seen from +z,
its vertices on the analytic wall (a stadium's two half circles get
segments/2 pieces each, rounded up, its flat flanks one), two triangles
per side quad and a fan per lid; every triangle is wound counter-clockwise
seen from outside and the mesh is closed. The jar axis is z and the jar
centre the origin. docs/meshes.md#test-meshes.

  scripts/mesh_gen.py cylinder --diameter 50 --length 64 --segments 64 -o cyl.stl
  scripts/mesh_gen.py stadium --width 50 --length 75 --depth 38.9 --segments 64 --ascii -o jar.stl
  scripts/mesh_gen.py cylinder --diameter 50 --length 64 --segments 16 -o cyl16.obj

`cad` writes a jar as CAD exports one (docs/meshes.md#a-cad-like-jar): the
stadium (or, with --length equal to --width, the cylinder) whose edges
between the side and the lids are filleted (--fillet R, mm, in
--fillet-segments facets per quarter turn), its outline spaced evenly
along its length (flanks too), and a lid seam: at --seam mm below the top
lid the rings above are turned half a spacing against those below, joined
by a zig-zag band one spacing high, as where a lid body meets a jar body. It prints the
triangle count and the volume the fillets remove (Pappus) on stderr.

  scripts/mesh_gen.py cad --segments 2048 --fillet 3 -o emax_cad.stl   # 1.1e5 triangles
"""
import argparse
import math
import struct
import sys


def outline(kind, segments, a, sx):
    """Section points (x, y), counter-clockwise from +z."""
    if kind == "cylinder" or sx <= 0.0:
        return [(a * math.cos(2 * math.pi * k / segments),
                 a * math.sin(2 * math.pi * k / segments))
                for k in range(segments)]
    h = (segments + 1) // 2  # arcs per half circle
    pts = []
    for j in range(h + 1):  # right half circle, -pi/2 .. pi/2
        t = -0.5 * math.pi + math.pi * j / h
        pts.append((sx + a * math.cos(t), a * math.sin(t)))
    for j in range(h + 1):  # left half circle, pi/2 .. 3 pi/2
        t = 0.5 * math.pi + math.pi * j / h
        pts.append((-sx + a * math.cos(t), a * math.sin(t)))
    return pts


def jar(kind, segments, a, sx, hz):
    """Vertices and triangles (index triples) of the closed jar."""
    ring = outline(kind, segments, a, sx)
    m = len(ring)
    v = [(x, y, -hz) for x, y in ring] + [(x, y, hz) for x, y in ring]
    v += [(0.0, 0.0, -hz), (0.0, 0.0, hz)]
    bc, tc = 2 * m, 2 * m + 1
    tris = []
    for k in range(m):
        k1 = (k + 1) % m
        tris += [(k, k1, m + k1), (k, m + k1, m + k),
                 (tc, m + k, m + k1), (bc, k1, k)]
    return v, tris


def cad_ring(a, sx, spacing, shift, d):
    """Stadium outline offset inwards by d, points evenly spaced (at the
    outer outline) from the right arc's bottom, counter-clockwise; shift in
    [0, 1): the fraction of a spacing every point is moved along."""
    na = max(4, int(round(math.pi * a / spacing)))
    nf = int(round(2.0 * sx / spacing)) if sx > 0.0 else 0
    r = a - d
    pts = []
    for cx, t0, fy in ((sx, -0.5 * math.pi, 1.0), (-sx, 0.5 * math.pi, -1.0)):
        for j in range(na):
            t = t0 + math.pi * (j + shift) / na
            pts.append((cx + r * math.cos(t), r * math.sin(t)))
        for j in range(nf):  # flank from this arc's end to the other arc
            x = cx - fy * 2.0 * sx * (j + shift) / nf
            pts.append((x, fy * r))
    return pts


def cad_jar(segments, a, sx, hz, rf, nfil, seam):
    """Vertices and triangles of the filleted, seamed jar (see the top)."""
    spacing = 2.0 * math.pi * a / segments
    z_seam = hz - seam
    levels = []  # (z, inward offset, shift)
    for k in range(nfil + 1):  # bottom fillet, from the lid up
        ph = 0.5 * math.pi * k / nfil
        levels.append((-hz + rf - rf * math.cos(ph), rf - rf * math.sin(ph), 0.0))
    levels.append((z_seam, 0.0, 0.0))
    levels.append((z_seam + spacing, 0.0, 0.5))  # the seam's zig-zag band
    for k in range(nfil, -1, -1):  # top fillet, up to the lid
        ph = 0.5 * math.pi * k / nfil
        levels.append((hz - rf + rf * math.cos(ph), rf - rf * math.sin(ph), 0.5))
    v, rings = [], []
    for z, d, sh in levels:
        ring = cad_ring(a, sx, spacing, sh, d)
        rings.append(list(range(len(v), len(v) + len(ring))))
        v += [(x, y, z) for x, y in ring]
    m = len(rings[0])
    tris = []
    for i in range(len(rings) - 1):
        lo, up = rings[i], rings[i + 1]
        if levels[i][2] == levels[i + 1][2]:
            for j in range(m):
                j1 = (j + 1) % m
                tris += [(lo[j], lo[j1], up[j1]), (lo[j], up[j1], up[j])]
        else:  # zig-zag: up[j] lies between lo[j] and lo[j + 1]
            for j in range(m):
                j1 = (j + 1) % m
                tris += [(lo[j], lo[j1], up[j]), (up[j], lo[j1], up[j1])]
    bc, tc = len(v), len(v) + 1
    v += [(0.0, 0.0, -hz), (0.0, 0.0, hz)]
    bot, top = rings[0], rings[-1]
    for j in range(m):
        j1 = (j + 1) % m
        tris += [(bc, bot[j1], bot[j]), (tc, top[j], top[j1])]
    return v, tris


def fillet_volume(a, sx, rf):
    """Volume the two lids' fillets remove (mm^3): the section between a
    square corner and a quarter circle, rf^2 (1 - pi/4), carried round the
    outline by its centroid, rf (10 - 3 pi) / (3 (4 - pi)) in from both
    walls (Pappus's theorem)."""
    area = rf * rf * (1.0 - 0.25 * math.pi)
    xc = rf * (10.0 - 3.0 * math.pi) / (3.0 * (4.0 - math.pi))
    return 2.0 * area * (4.0 * sx + 2.0 * math.pi * (a - xc))


def normal(p, q, r):
    u = [q[i] - p[i] for i in range(3)]
    w = [r[i] - p[i] for i in range(3)]
    n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
         u[0] * w[1] - u[1] * w[0]]
    ln = math.sqrt(sum(c * c for c in n)) or 1.0
    return [c / ln for c in n]


def write_stl_binary(f, v, tris):
    f.write(b"millsim mesh_gen.py".ljust(80, b" "))
    f.write(struct.pack("<I", len(tris)))
    for t in tris:
        p = [v[i] for i in t]
        f.write(struct.pack("<3f", *normal(*p)))
        for q in p:
            f.write(struct.pack("<3f", *q))
        f.write(b"\0\0")


def write_stl_ascii(f, v, tris):
    out = ["solid jar"]
    for t in tris:
        p = [v[i] for i in t]
        out.append("  facet normal %.9g %.9g %.9g" % tuple(normal(*p)))
        out.append("    outer loop")
        for q in p:
            out.append("      vertex %.9g %.9g %.9g" % q)
        out.append("    endloop")
        out.append("  endfacet")
    out.append("endsolid jar")
    f.write(("\n".join(out) + "\n").encode())


def write_obj(f, v, tris):
    out = ["# millsim mesh_gen.py"]
    out += ["v %.17g %.17g %.17g" % q for q in v]
    out += ["f %d %d %d" % (t[0] + 1, t[1] + 1, t[2] + 1) for t in tris]
    f.write(("\n".join(out) + "\n").encode())


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("kind", choices=["cylinder", "stadium", "cad"])
    ap.add_argument("--segments", type=int, default=64,
                    help="pieces per full turn of the curved wall (>= 8)")
    ap.add_argument("--diameter", type=float, default=50.0,
                    help="cylinder: inner diameter, mm")
    ap.add_argument("--width", type=float, default=50.0,
                    help="stadium: width of the section (y), mm")
    ap.add_argument("--length", type=float, default=None,
                    help="cylinder: length along the axis; stadium: length "
                         "of the section (x), mm")
    ap.add_argument("--depth", type=float, default=38.9,
                    help="stadium: depth along the axis, mm")
    ap.add_argument("--fillet", type=float, default=3.0,
                    help="cad: fillet radius of the lid edges, mm")
    ap.add_argument("--fillet-segments", type=int, default=8,
                    help="cad: facets per fillet (a quarter turn)")
    ap.add_argument("--seam", type=float, default=None,
                    help="cad: the lid seam's depth below the top lid, mm "
                         "(default: a quarter of the depth)")
    ap.add_argument("--ascii", action="store_true", help="ASCII STL")
    ap.add_argument("-o", "--out", required=True,
                    help="output file: .stl (binary unless --ascii) or .obj")
    a = ap.parse_args(argv)
    if a.segments < 8:
        ap.error("--segments: must be at least 8")
    if a.kind == "cylinder":
        length = 64.0 if a.length is None else a.length
        v, tris = jar("cylinder", a.segments, 0.5 * a.diameter, 0.0,
                      0.5 * length)
    elif a.kind == "stadium":
        length = 75.0 if a.length is None else a.length
        if length < a.width:
            ap.error("--length: must be >= --width for a stadium")
        v, tris = jar("stadium", a.segments, 0.5 * a.width,
                      0.5 * (length - a.width), 0.5 * a.depth)
    else:
        length = 75.0 if a.length is None else a.length
        if length < a.width:
            ap.error("--length: must be >= --width")
        seam = 0.25 * a.depth if a.seam is None else a.seam
        if not 0.0 < a.fillet < 0.5 * min(a.width, a.depth):
            ap.error("--fillet: must be in (0, half the width and depth)")
        if a.fillet_segments < 1:
            ap.error("--fillet-segments: must be at least 1")
        if not a.fillet < seam < a.depth - a.fillet - 1.0:
            ap.error("--seam: must lie on the straight side, between the "
                     "fillets")
        aa, sx = 0.5 * a.width, 0.5 * (length - a.width)
        v, tris = cad_jar(a.segments, aa, sx, 0.5 * a.depth, a.fillet,
                          a.fillet_segments, seam)
        vol = (math.pi * aa * aa + 4.0 * aa * sx) * a.depth
        vf = fillet_volume(aa, sx, a.fillet)
        print("%d triangles; the fillets remove %.6g mm^3 of %.6g "
              "(%.4f %%)" % (len(tris), vf, vol, 100.0 * vf / vol),
              file=sys.stderr)
    with open(a.out, "wb") as f:
        if a.out.endswith(".obj"):
            write_obj(f, v, tris)
        elif a.ascii:
            write_stl_ascii(f, v, tris)
        else:
            write_stl_binary(f, v, tris)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
