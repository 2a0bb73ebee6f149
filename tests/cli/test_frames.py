#!/usr/bin/python3
"""test_frames.py MILLSIM [--vtk] — `millsim run --frames` (docs/frames.md).

Runs a short Emax job with frames, parses every written file back with the
standard library (xml.etree, base64, struct) and checks the numbers against
the physics and against what the run itself reports:

- run.pvd lists every frame, media (part 0) and jar (part 1), at strictly
  increasing times equal to each file's TimeValue; no other frame files;
- each media file has one point per medium, in id order (ids 0..n-1),
  radius = half the media diameter, finite vectors; at t = 0 the media are
  placed at rest, not touching, so velocity and spin are 0 and the force is
  exactly m g; every centre is inside the chamber (at most 5 % of a radius
  of overlap with a wall) in the jar frame x_jar = Q^T (x - c);
- the jar pose is the Emax paper's circular translation (Eq. 1):
  c(t) = R (cos wt - 1, sin wt, 0), v = c', Q = I, w = 0;
- the jar vertices lie on the default stadium (75 x 50 mm, 125 mL) and the
  mesh's volume (divergence theorem) is that of the inscribed polygon;
- the window's first frame (phase 2) and the last (phase 3) differ in
  kinetic and potential energy by exactly the result's energy balance;
- frames do not change the result (same JSON as a run without them);
- bad --frames / --frame-every values are refused with exit status 2 and a
  message naming the flag; a file that cannot be written stops the run
  with status 1 naming the file, and run.pvd lists the frames before it.

With --vtk, one media file and one jar file are also read with VTK's own
reader (Debian's python3-vtk9, vtkXMLPolyDataReader) and must agree with
the stdlib parse. Without python3-vtk9 that part FAILS when MS_REQUIRE_VTK=1
(as scripts/test.sh sets), and otherwise exits 77 (ctest: skipped) saying so.
"""
import base64
import json
import math
import os
import re
import struct
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

MS = sys.argv[1]
WANT_VTK = "--vtk" in sys.argv[2:]

# The job: everything the checks need is given explicitly.
RHO = 5900.0
G = [0.0, -9.81, 0.0]
D_MM = 10.0
RPM = 800.0
R_SUN = 0.017
SETTLE, WARM, MEAS = 0.03, 0.03, 0.04
EVERY = 0.005
JOB = {
    "mill": "emax", "speed_rpm": RPM, "media_diameter_mm": D_MM,
    "filling_ratio": 0.3, "seed": 3, "sun_radius_mm": 1e3 * R_SUN,
    "gravity_m_s2": G,
    "material": {"density_kg_m3": RHO, "shear_modulus_pa": 8e10,
                 "poisson_ratio": 0.3},
    "time": {"settle_s": SETTLE, "warmup_s": WARM, "measure_s": MEAS},
}

failures = 0
checks = 0  # a run that made no check fails (it tested nothing)


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAIL " + what, file=sys.stderr)


def run(args):
    p = subprocess.run([MS] + args, capture_output=True, text=True,
                       timeout=600)
    return p.returncode, p.stdout, p.stderr


# ------------------------------------------------------------ parsing

TYPES = {"Float64": ("d", 8), "Int32": ("i", 4), "Int64": ("q", 8),
         "UInt32": ("I", 4)}


def decode(el, order):
    """Values of a binary DataArray: base64 of a UInt32 byte count, then
    the values."""
    raw = base64.b64decode(el.text.strip(), validate=True)
    (nbytes,) = struct.unpack(order + "I", raw[:4])
    if len(raw) != 4 + nbytes:
        raise ValueError("%s: header says %d bytes, %d follow"
                         % (el.get("Name"), nbytes, len(raw) - 4))
    code, size = TYPES[el.get("type")]
    vals = struct.unpack("%s%d%s" % (order, nbytes // size, code), raw[4:])
    ncomp = int(el.get("NumberOfComponents", "1"))
    if ncomp == 1:
        return list(vals)
    return [list(vals[k:k + ncomp]) for k in range(0, len(vals), ncomp)]


def read_vtp(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData", path
    order = "<" if root.get("byte_order") == "LittleEndian" else ">"
    pd = root.find("PolyData")
    field = {}  # one tuple each: a flat list of its components
    for a in pd.find("FieldData").findall("DataArray"):
        v = decode(a, order)
        field[a.get("Name")] = v[0] if isinstance(v[0], list) else v
    piece = pd.find("Piece")
    out = {"field": field, "attrs": dict(piece.attrib)}
    out["points"] = decode(piece.find("Points").find("DataArray"), order)
    pdata = piece.find("PointData")
    out["pointdata"] = ({a.get("Name"): decode(a, order)
                         for a in pdata.findall("DataArray")}
                        if pdata is not None else {})
    for cells in ("Verts", "Polys"):
        c = piece.find(cells)
        if c is not None:
            out[cells] = {a.get("Name"): decode(a, order)
                          for a in c.findall("DataArray")}
    return out


def read_pvd(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(d.get("timestep")), int(d.get("part")), d.get("file"))
            for d in root.find("Collection").findall("DataSet")]


# ------------------------------------------------------------- physics

def stadium_gap(p, a, sx):
    """Gap of a jar-frame point to the stadium's side wall (core/dem/chamber.h)."""
    x, y = p[0], p[1]
    if -sx <= x <= sx:
        return a - abs(y)
    cx = sx if x > sx else -sx
    return a - math.hypot(x - cx, y)


def to_jar(x, c, q):
    d = [x[k] - c[k] for k in range(3)]
    return [sum(q[3 * r + k] * d[r] for r in range(3)) for k in range(3)]


def energies(fr, m, inertia):
    v, w, x = fr["pointdata"]["velocity"], fr["pointdata"]["angular_velocity"], fr["points"]
    kt = sum(c * c for vi in v for c in vi)
    kr = sum(c * c for wi in w for c in wi)
    pe = -sum(G[k] * xi[k] for xi in x for k in range(3))
    return 0.5 * m * kt + 0.5 * inertia * kr, m * pe


def emax_pose(t):
    if t <= 0.0:
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    w = 2.0 * math.pi * RPM / 60.0
    ph = w * t
    return ([R_SUN * (math.cos(ph) - 1.0), R_SUN * math.sin(ph), 0.0],
            [-R_SUN * w * math.sin(ph), R_SUN * w * math.cos(ph), 0.0])


def close(a, b, tol):
    return abs(a - b) <= tol


# --------------------------------------------------------------- tests

def test_series(tmp):
    job = os.path.join(tmp, "job.json")
    with open(job, "w") as f:
        json.dump(JOB, f)
    out = os.path.join(tmp, "frames")
    rc, so, se = run(["run", "--job", job, "--json", "--frames", out,
                      "--frame-every", str(EVERY)])
    check(rc == 0, "run with frames: status %d: %s" % (rc, se))
    if rc != 0:
        return None
    res = json.loads(so)
    rc, so0, se = run(["run", "--job", job, "--json"])
    check(rc == 0, "run without frames")
    res0 = json.loads(so0)
    res.pop("performance")
    res0.pop("performance")
    check(res == res0, "frames changed the result")

    n = res["media_count"]
    dt = res["timestep_s"]
    r = 0.5e-3 * D_MM
    m = RHO * 4.0 / 3.0 * math.pi * r * r * r  # as core/dem/dem.c
    inertia = 0.4 * m * r * r

    pvd = read_pvd(os.path.join(out, "run.pvd"))
    media = [e for e in pvd if e[1] == 0]
    jars = [e for e in pvd if e[1] == 1]
    files = sorted(os.listdir(out))
    check(len(media) == len(jars) and len(media) >= (SETTLE + WARM + MEAS) / EVERY,
          "pvd: %d media and %d jar entries" % (len(media), len(jars)))
    check(sorted(e[2] for e in pvd) == sorted(f for f in files if f.endswith(".vtp")),
          "pvd lists exactly the .vtp files of the directory")
    check(not [f for f in files if f.endswith(".tmp")], "no temporary left")
    for part in (media, jars):
        ts = [e[0] for e in part]
        check(all(b > a for a, b in zip(ts, ts[1:])), "pvd times increase")
        check(all(b - a <= EVERY + 1.5 * dt for a, b in zip(ts, ts[1:])),
              "no gap between frames longer than the interval")
    check([re.sub(r"\D", "", e[2]) for e in media] ==
          ["%06d" % k for k in range(len(media))], "frames numbered 0, 1, ...")

    frames = []
    prev_phase = 0
    worst_overlap = 0.0
    for (t, _, fm), (tj, _, fj) in zip(media, jars):
        fr = read_vtp(os.path.join(out, fm))
        jr = read_vtp(os.path.join(out, fj))
        fd = fr["field"]
        check(fd["TimeValue"][0] == t and jr["field"]["TimeValue"][0] == tj == t,
              "%s: TimeValue = pvd timestep" % fm)
        check(fd == jr["field"], "%s: media and jar field data agree" % fm)
        ph = fd["phase"][0]
        check(prev_phase <= ph <= 3, "%s: phases in order" % fm)
        prev_phase = ph
        # the jar pose: Emax paper Eq. 1 at the mill clock
        tm = fd["mill_time"][0]
        check(close(tm, t - SETTLE, 1.5 * dt), "%s: mill clock" % fm)
        c, v = emax_pose(tm)
        check(all(close(fd["jar_center"][k], c[k], 1e-12) for k in range(3)),
              "%s: jar centre %s, Eq. 1 gives %s" % (fm, fd["jar_center"], c))
        check(all(close(fd["jar_velocity"][k], v[k], 1e-9) for k in range(3)),
              "%s: jar velocity" % fm)
        check(fd["jar_angular_velocity"] == [0.0, 0.0, 0.0], "%s: no spin" % fm)
        q = fd["jar_rotation"]
        check(q == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "%s: the Emax jar does not turn" % fm)
        # media
        pd = fr["pointdata"]
        check(int(fr["attrs"]["NumberOfPoints"]) == n == len(fr["points"]),
              "%s: %s points for %d media" % (fm, fr["attrs"]["NumberOfPoints"], n))
        check(pd["id"] == list(range(n)), "%s: ids 0..n-1 in order" % fm)
        check(all(x == r for x in pd["radius"]), "%s: radius = d/2" % fm)
        check(fr["Verts"]["connectivity"] == list(range(n)) and
              fr["Verts"]["offsets"] == list(range(1, n + 1)), "%s: one vertex per medium" % fm)
        for name in ("velocity", "angular_velocity", "force"):
            check(len(pd[name]) == n and all(math.isfinite(c) for vec in pd[name] for c in vec),
                  "%s: %s finite" % (fm, name))
        cc = c
        jar_pts = jr["points"]
        # the jar, moved back to the jar frame, is the default stadium
        pj = [to_jar(p, cc, q) for p in jar_pts]
        a = max(abs(p[1]) for p in pj)
        sx = max(abs(p[0]) for p in pj) - a
        hz = max(abs(p[2]) for p in pj)
        check(close(a, 0.025, 1e-12) and close(sx, 0.0125, 1e-12),
              "%s: stadium 75 x 50 mm (a %.9g, sx %.9g)" % (fj, a, sx))
        check(all(close(stadium_gap(p, a, sx), 0.0, 1e-12) for p in pj
                  if not (abs(p[0]) < 1e-12 and abs(p[1]) < 1e-12)),
              "%s: jar vertices on the stadium wall" % fj)
        for x in fr["points"]:
            p = to_jar(x, cc, q)
            gap = min(stadium_gap(p, a, sx), hz - abs(p[2]))
            worst_overlap = max(worst_overlap, (r - gap) / r)
        frames.append((fr, jr, ph))
    print("  %d frames of %d media; largest wall overlap %.3g %% of r"
          % (len(frames), n, 100.0 * worst_overlap), file=sys.stderr)
    check(worst_overlap < 0.05, "media inside the chamber")

    # the jar mesh: closed, volume of the inscribed polygon (-> 125 mL)
    jr = frames[0][1]
    tri = jr["Polys"]["connectivity"]
    check(jr["Polys"]["offsets"] == list(range(3, len(tri) + 1, 3)), "triangles")
    pts = jr["points"]
    vol = 0.0
    for k in range(0, len(tri), 3):
        a_, b_, c_ = pts[tri[k]], pts[tri[k + 1]], pts[tri[k + 2]]
        vol += (a_[0] * (b_[1] * c_[2] - b_[2] * c_[1]) +
                a_[1] * (b_[2] * c_[0] - b_[0] * c_[2]) +
                a_[2] * (b_[0] * c_[1] - b_[1] * c_[0])) / 6.0
    check(125e-6 * (1 - 2e-3) < vol < 125e-6, "jar volume %.6g mL" % (vol * 1e6))

    # t = 0: placed at rest, nothing touches: v = w = 0, F = m g exactly
    f0 = frames[0][0]
    check(f0["field"]["TimeValue"][0] == 0.0 and frames[0][2] == 0, "first frame at t = 0, settling")
    check(all(c == 0.0 for vec in f0["pointdata"]["velocity"] for c in vec), "at rest at t = 0")
    mg = [m * g for g in G]
    check(all(f == mg for f in f0["pointdata"]["force"]), "F = m g at t = 0")

    # the window: first frame of phase 2, last frame phase 3
    first = next(k for k, f in enumerate(frames) if f[2] == 2)
    check(frames[-1][2] == 3 and frames[first - 1][2] == 1, "phases 1 -> 2 -> 3")
    t_w = frames[first][0]["field"]["TimeValue"][0]
    check(close(t_w, SETTLE + WARM, 1.5 * dt), "window starts at settle + warm-up")
    check(close(frames[-1][0]["field"]["TimeValue"][0], SETTLE + WARM + MEAS, 1.5 * dt),
          "last frame at the end")
    ke0, pe0 = energies(frames[first][0], m, inertia)
    ke1, pe1 = energies(frames[-1][0], m, inertia)
    eb = res["energy_balance"]
    print("  window: dKE %.12g J (result %.12g), dPE %.12g J (result %.12g)"
          % (ke1 - ke0, eb["kinetic_change_j"], pe1 - pe0, eb["potential_change_j"]),
          file=sys.stderr)
    check(close(ke1 - ke0, eb["kinetic_change_j"], 1e-10 * (ke0 + ke1)), "dKE = result")
    check(close(pe1 - pe0, eb["potential_change_j"], 1e-10 * (abs(pe0) + abs(pe1))),
          "dPE = result")
    return out


def test_refusals(tmp):
    base = ["run", "--mill", "emax", "--speed", "800", "--media", "10",
            "--filling", "0.3", "--settle", "0.002", "--warmup", "0.001",
            "--measure", "0.002"]
    d = os.path.join(tmp, "bad")
    afile = os.path.join(tmp, "afile")
    open(afile, "w").close()
    cases = [
        (["--frames", d, "--frame-every", "0"], "--frame-every", "> 0"),
        (["--frames", d, "--frame-every", "-1"], "--frame-every", "> 0"),
        (["--frames", d, "--frame-every", "abc"], "--frame-every", "finite number"),
        (["--frame-every", "0.01"], "--frame-every", "needs --frames"),
        (["--frames", d, "--frame-every", "1e-7", "--measure", "0.05"],
         "--frame-every", "limit of 10000"),
        (["--frames", afile], "--frames", "not a directory"),
        (["--frames", os.path.join(afile, "sub")], "--frames", "cannot create"),
        (["--frames", ""], "--frames", "expected a directory"),
    ]
    for extra, flag, text in cases:
        rc, so, se = run(base + extra)
        check(rc == 2 and se.startswith("millsim: " + flag) and text in se and so == "",
              "%s: status %d, %r" % (" ".join(extra), rc, se.strip()))
    check(not os.path.exists(d), "a refused request made no directory")
    if os.geteuid() != 0:
        ro = os.path.join(tmp, "ro")
        os.mkdir(ro, 0o500)
        rc, so, se = run(base + ["--frames", ro])
        check(rc == 2 and "not writable" in se, "read-only directory: %r" % se)
    else:
        print("  note: running as root, a read-only directory cannot be "
              "made; the write-failure case below covers a failing write",
              file=sys.stderr)

    # a frame that cannot be written: a directory where media_000002.vtp
    # goes (rename fails). The run stops, names the file, keeps 0 and 1.
    w = os.path.join(tmp, "wfail")
    os.makedirs(os.path.join(w, "media_000002.vtp", "x"))
    rc, so, se = run(base + ["--frames", w, "--frame-every", "0.0005"])
    check(rc == 1 and "media_000002.vtp" in se and so == "",
          "write failure: status %d, %r" % (rc, se.strip()))
    pvd = read_pvd(os.path.join(w, "run.pvd"))
    check([e[2] for e in pvd] == ["media_000000.vtp", "jar_000000.vtp",
                                  "media_000001.vtp", "jar_000001.vtp"],
          "after the failure run.pvd lists the complete frames: %s" % pvd)
    check(not [f for f in os.listdir(w) if f.endswith(".tmp")], "no temporary left")


def test_vtk(out):
    try:
        from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
    except ImportError as e:
        if os.environ.get("MS_REQUIRE_VTK") == "1":
            check(False, "python3-vtk9 is required (MS_REQUIRE_VTK=1) but "
                  "cannot be imported: %s" % e)
            return
        print("SKIPPED: python3-vtk9 not installed (scripts/setup.sh "
              "installs it); the VTK reader check did not run", file=sys.stderr)
        sys.exit(77)
    files = sorted(f for f in os.listdir(out) if f.endswith(".vtp"))
    pick = [f for f in files if f.startswith("media_")][-1]
    jar = [f for f in files if f.startswith("jar_")][-1]
    for name in (pick, jar):
        rd = vtkXMLPolyDataReader()
        rd.SetFileName(os.path.join(out, name))
        rd.Update()
        check(rd.GetErrorCode() == 0, "%s: VTK reader error %d" % (name, rd.GetErrorCode()))
        o = rd.GetOutput()
        mine = read_vtp(os.path.join(out, name))
        check(o.GetNumberOfPoints() == len(mine["points"]), "%s: VTK point count" % name)
        check(all(list(o.GetPoint(k)) == mine["points"][k]
                  for k in range(o.GetNumberOfPoints())), "%s: VTK points" % name)
        fd = o.GetFieldData()
        check(fd.GetArray("TimeValue").GetTuple1(0) == mine["field"]["TimeValue"][0],
              "%s: VTK TimeValue" % name)
        if name.startswith("media_"):
            check(o.GetNumberOfVerts() == len(mine["points"]), "%s: VTK verts" % name)
            pd = o.GetPointData()
            for arr in ("radius", "id", "velocity", "angular_velocity", "force"):
                a = pd.GetArray(arr)
                ok = a is not None and a.GetNumberOfTuples() == len(mine["points"])
                if ok:
                    for k in range(a.GetNumberOfTuples()):
                        got = list(a.GetTuple(k))
                        want = mine["pointdata"][arr][k]
                        want = want if isinstance(want, list) else [want]
                        if got != [float(x) for x in want]:
                            ok = False
                            break
                check(ok, "%s: VTK array %s equals the stdlib parse" % (name, arr))
        else:
            check(o.GetNumberOfPolys() == len(mine["Polys"]["offsets"]), "%s: VTK polys" % name)
        print("  VTK's vtkXMLPolyDataReader reads %s: %d points"
              % (name, o.GetNumberOfPoints()), file=sys.stderr)


def main():
    with tempfile.TemporaryDirectory(prefix="ms_frames.") as tmp:
        out = test_series(tmp)
        if WANT_VTK:
            if out:
                test_vtk(out)
        else:
            test_refusals(tmp)
    if failures:
        print("%d check(s) failed" % failures, file=sys.stderr)
        return 1
    if checks == 0:
        print("FAIL the test made no check", file=sys.stderr)
        return 1
    print("ok   frames%s" % (" read by VTK" if WANT_VTK else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
