#!/usr/bin/env python3
"""Sanity study of issue 2: our Emax results beside the paper's model
equations (Burmeister et al. 2022, Eqs. 12-16, Tables 5-9, phi = 0.3).

Runs `millsim run --json` for the Emax with 10 mm media at 600/800/1000/
1200 rpm and for 5, 7 and 10 mm at 800 rpm (filling 0.3), prints a
Markdown table of collision frequency, mean SE_normal, P_total (and
P_normal, SE_total) beside the paper's equations, and the exponents fitted
to our own runs (least squares in log space) beside the paper's.

    python3 bench/sanity.py [--millsim build/cli/millsim] [--warmup 1]
                            [--measure 4] [--out results.json]
Nothing is tuned: the DEM parameters are the paper's Tables 1-2.
"""
import argparse
import json
import math
import os
import subprocess
import sys

PAPER = {  # Tables 5-9, phi = 0.3; n in rpm, d in mm
    "power_total": (1.06e-7, 2.84, 0.0),
    "power_normal": (6.75e-9, 2.91, 0.50),
    "se_normal": (1.00e-15, 2.29, 4.41),
    "se_total": (6.90e-15, 2.37, 3.76),
    "cf": (1.28e7, 0.51, -3.84),
}


def paper(q, n, d):
    k, a, b = PAPER[q]
    return k * n ** a * d ** b


def ours(r, q):
    return {
        "power_total": r["power_w"]["total"],
        "power_normal": r["power_w"]["normal"],
        "se_normal": r["stressing_energy_j"]["normal_mean"],
        "se_total": r["stressing_energy_j"]["total_mean"],
        "cf": r["collision_frequency_hz"],
    }[q]


def slope(xs, ys):
    lx = [math.log(x) for x in xs]
    ly = [math.log(y) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    sxx = sum((x - mx) ** 2 for x in lx)
    b = sum((x - mx) * (y - my) for x, y in zip(lx, ly)) / sxx
    if len(xs) > 2:
        res = [y - my - b * (x - mx) for x, y in zip(lx, ly)]
        se = math.sqrt(sum(e * e for e in res) / (len(xs) - 2) / sxx)
    else:
        se = float("nan")
    return b, se


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--millsim", default="build/cli/millsim")
    ap.add_argument("--warmup", type=float, default=1.0)
    ap.add_argument("--measure", type=float, default=4.0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--load", default=None, help="reuse a results file")
    args = ap.parse_args()

    cases = [(n, 10) for n in (600, 800, 1000, 1200)] + [(800, 5), (800, 7)]
    results = {}
    if args.load:
        with open(args.load) as f:
            results = {tuple(map(float, k.split("/"))): v
                       for k, v in json.load(f).items()}
    for n, d in cases:
        if (n, d) in results:
            continue
        cmd = [args.millsim, "run", "--mill", "emax", "--speed", str(n),
               "--media", str(d), "--filling", "0.3", "--warmup",
               str(args.warmup), "--measure", str(args.measure), "--json",
               "--no-progress"]
        print("running", " ".join(cmd), file=sys.stderr)
        out = subprocess.run(cmd, check=True, capture_output=True, text=True)
        results[(n, d)] = json.loads(out.stdout)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"%g/%g" % k: v for k, v in results.items()}, f,
                      indent=1)

    print("| n (rpm) | d (mm) | N | CF ours (1/s) | CF paper | "
          "SE_n ours (J) | SE_n paper | SE_t ours (J) | SE_t paper | "
          "P_n ours (W) | P_n paper | P_total ours (W) | P_total paper | "
          "P_drive ours (W) |")
    print("|" + "---|" * 14)
    for n, d in sorted(results, key=lambda k: (k[1] != 10, k[1], k[0])):
        r = results[(n, d)]
        se = r["stderr"]
        print("| %g | %g | %d | %.3g ± %.1g | %.3g | %.3g ± %.1g | %.3g | "
              "%.3g | %.3g | %.3g | %.3g | %.3g ± %.1g | %.3g | %.3g |" % (
                  n, d, r["media_count"], ours(r, "cf"),
                  se["collision_frequency_hz"], paper("cf", n, d),
                  ours(r, "se_normal"), se["normal_mean"],
                  paper("se_normal", n, d), ours(r, "se_total"),
                  paper("se_total", n, d), ours(r, "power_normal"),
                  paper("power_normal", n, d), ours(r, "power_total"),
                  se["power_total"], paper("power_total", n, d),
                  r["power_w"]["drive"]))
    print()
    print("| quantity | exponent of n, ours (10 mm, 600-1200 rpm) | paper | "
          "exponent of d, ours (5/7/10 mm, 800 rpm) | paper |")
    print("|---|---|---|---|---|")
    speeds = [(n, 10) for n in (600, 800, 1000, 1200)]
    sizes = [(800, d) for d in (5, 7, 10)]
    names = {"cf": "CF (Eq. 16)", "se_normal": "SE_normal (Eq. 14)",
             "se_total": "SE_total (Eq. 15)",
             "power_normal": "P_normal (Eq. 13)",
             "power_total": "P_total (Eq. 12)"}
    for q in ("cf", "se_normal", "se_total", "power_normal", "power_total"):
        a, sa = slope([k[0] for k in speeds],
                      [ours(results[k], q) for k in speeds])
        b, sb = slope([k[1] for k in sizes],
                      [ours(results[k], q) for k in sizes])
        print("| %s | %.2f ± %.2f | %.2f | %.2f ± %.2f | %.2f |" % (
            names[q], a, sa, PAPER[q][1], b, sb, PAPER[q][2]))


if __name__ == "__main__":
    main()
