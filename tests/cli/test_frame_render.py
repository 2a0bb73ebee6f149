"""scripts/render_frame.py on frames that `millsim run --frames` wrote: the
picture of docs/frames.md is made from the written files by VTK's own
readers and renderer, so this checks that such a picture comes out and
shows the charge.

usage: test_frame_render.py MILLSIM RENDER_SCRIPT

Checked: the PNG has the asked size; the media are drawn (coloured pixels
against the white background, a few per cent of the picture or more, and
not everything); a frame index outside run.pvd and a directory without
run.pvd are refused with exit 2 and a message naming them. Needs
python3-vtk9 and xvfb: without them it FAILS when MS_REQUIRE_VTK=1 (as
scripts/test.sh sets), else exits 77 (ctest: skipped) saying so.
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

fails = 0
checks = 0


def check(ok, what):
    global fails, checks
    checks += 1
    if not ok:
        fails += 1
        print("FAIL: " + what)


def png_pixels(path):
    """-> (width, height, rows of RGB(A) tuples) of an 8-bit RGB/RGBA PNG."""
    with open(path, "rb") as fh:
        data = fh.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            if depth != 8 or ctype not in (2, 6):
                raise ValueError("PNG depth %d colour type %d" % (depth, ctype))
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):  # undo the PNG filters (RFC 2083, 6)
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
        rows.append([tuple(line[x * bpp:x * bpp + 3]) for x in range(w)])
        prev = line
    return w, h, rows


def main(millsim, script):
    missing = []
    try:
        import vtk  # noqa: F401
    except ImportError:
        missing.append("python3-vtk9")
    if not os.environ.get("DISPLAY") and shutil.which("Xvfb") is None:
        missing.append("xvfb")
    if missing:
        if os.environ.get("MS_REQUIRE_VTK") == "1":
            check(False, "%s required (MS_REQUIRE_VTK=1) but missing"
                  % ", ".join(missing))
            return
        print("SKIP: %s not installed (apt-get install %s)"
              % (", ".join(missing), " ".join(missing)))
        sys.exit(77)
    tmp = tempfile.mkdtemp(prefix="ms_render.")
    try:
        frames = os.path.join(tmp, "frames")
        p = subprocess.run([millsim, "run", "--mill", "emax", "--speed", "800",
                            "--media", "10", "--filling", "0.3", "--settle",
                            "0.05", "--warmup", "0.02", "--measure", "0.02",
                            "--frames", frames, "--frame-every", "0.01",
                            "--no-progress"], capture_output=True, timeout=300)
        check(p.returncode == 0, "millsim run --frames: %s" % p.stderr)
        out = os.path.join(tmp, "frame.png")
        p = subprocess.run([sys.executable, script, frames, out, "--size",
                            "400x300"], capture_output=True, text=True,
                           timeout=120)
        check(p.returncode == 0, "render_frame.py: exit %d %s" %
              (p.returncode, p.stderr[-400:]))
        if p.returncode == 0:
            w, h, rows = png_pixels(out)
            check((w, h) == (400, 300), "PNG %dx%d, asked 400x300" % (w, h))
            px = [c for r in rows for c in r]
            white = sum(1 for c in px if min(c) > 245)
            vivid = sum(1 for c in px if max(c) - min(c) > 120)
            print("frame.png: %d px, %.1f %% background, %.1f %% vivid "
                  "(media coloured by speed)" %
                  (len(px), 100.0 * white / len(px), 100.0 * vivid / len(px)))
            check(0.05 < white / len(px) < 0.98, "a background and a "
                  "picture on it (%.3f white)" % (white / len(px)))
            check(vivid / len(px) > 0.02, "the media are drawn in colour "
                  "(%.3f of the pixels)" % (vivid / len(px)))
        p = subprocess.run([sys.executable, script, frames, out, "--frame",
                            "999"], capture_output=True, text=True,
                           timeout=120)
        check(p.returncode == 2 and "--frame 999" in p.stderr,
              "a frame outside run.pvd: exit %d %s" % (p.returncode, p.stderr))
        p = subprocess.run([sys.executable, script, tmp, out],
                           capture_output=True, text=True, timeout=120)
        check(p.returncode == 2 and "run.pvd" in p.stderr,
              "no run.pvd: exit %d %s" % (p.returncode, p.stderr))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
    print("%d checks, %d failed" % (checks, fails))
    if checks == 0:
        print("FAIL: the test made no check")  # it tested nothing
    sys.exit(1 if fails or checks == 0 else 0)
