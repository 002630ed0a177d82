#!/usr/bin/env python3
"""Side-by-side benchmark of rhplan's fast marching against scikit-fmm and
eikonalfm.

    python3 benches/compare_fmm.py [--runs N] [--check] [--sizes 1024,2048,4096]

Sets up its own virtual environment (default /tmp/rhplan-bench-venv, or
$RHPLAN_BENCH_VENV) with numpy, scikit-fmm and eikonalfm (a C++ fast
marching) from PyPI, then re-runs itself inside it. The rhplan binary is $RHPLAN_BIN, else $CARGO_TARGET_DIR/release/rhplan
when CARGO_TARGET_DIR is set, else target/release/rhplan in this repository
(build it first: `cargo build --release`). It is driven through

    rhplan levelset --slowness IN.npy --cell-size H --goal ROW,COL --out Q.npy --order 2

and its `solve_ms=` line (the solve alone). scikit-fmm and eikonalfm run in
this process, timed with time.perf_counter around `skfmm.travel_time` and
`eikonalfm.fast_marching` (order 2) only. All run on one core (`taskset -c 0`,
os.sched_setaffinity), best of N runs each.

Cases (cell size h = 1 m throughout, so errors are in cells as well as meters):
- uniform n×n grids, n = 1024, 2048, 4096 (--sizes), unit slowness, source
  at the center of cell (n/2, n/2). Error: against the exact distance from
  that center. scikit-fmm cannot start from a point: it gets
  phi = distance − r0 with r0 = 2 h, so its zero contour is a circle of
  radius r0 around the source; travel_time then measures the time to that
  circle and r0 is added back. eikonalfm starts from the grid point itself
  (its grid points are rhplan's cell centers), velocity 1/slowness. All are
  scored on the same cells, those outside the circle.
- variable: 1024², slowness 1 + 0.5·sin·sin (a smooth field, flat within 8 m
  of the source so that both solvers start on uniform ground, as a goal in
  open water does) and rectangular obstacles (inf for rhplan, masked for
  scikit-fmm). Error: against rhplan's second-order solution on a 5× finer
  grid (5120², cell 0.2 m), read at the coarse cell centers, which are fine
  cell centers because the factor is odd (no interpolation). eikonalfm needs
  a positive velocity everywhere: obstacles get 1e-12 (a slowness of 1e12,
  which no path crosses), and are not scored. Scored on cells finite in all
  solutions and outside the r0 circle.

Targets (issue 4): at 1024² and 2048², rhplan's solve takes at most 0.25× the
time of scikit-fmm's, and its max and mean errors are no larger than
scikit-fmm's order 2 (eikonalfm's errors are printed beside them, not
checked). With --check the script exits with status 1 when a
target is missed.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
VENV = Path(os.environ.get("RHPLAN_BENCH_VENV", "/tmp/rhplan-bench-venv"))
R0 = 2.0  # radius (in cells) of scikit-fmm's initial circle
RATIO_TARGET = 0.25
TIMED_SIZES = (1024, 2048)  # the sizes the time target applies to


def ensure_venv():
    """Re-executes this script in the benchmark venv, creating it (and
    installing numpy and scikit-fmm) when needed."""
    python = VENV / "bin" / "python"
    if Path(sys.prefix).resolve() == VENV.resolve():
        return
    if not python.exists():
        print(f"creating venv {VENV}", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    probe = subprocess.run([str(python), "-c", "import numpy, skfmm, eikonalfm"],
                           capture_output=True)
    if probe.returncode != 0:
        print("installing numpy, scikit-fmm and eikonalfm", flush=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", "numpy", "scikit-fmm", "eikonalfm"],
            check=True,
        )
    os.execv(str(python), [str(python), str(Path(__file__).resolve())] + sys.argv[1:])


def rhplan_binary():
    if "RHPLAN_BIN" in os.environ:
        return Path(os.environ["RHPLAN_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    if not target.is_absolute():
        target = REPO / target
    return target / "release" / "rhplan"


def pin_to_core0():
    """Pins this process (scikit-fmm runs in it) to CPU 0."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})


def run_rhplan(binary, slowness, h, goal, workdir, runs, order=2):
    """Solves with the rhplan binary `runs` times; returns (best solve_ms, Q)."""
    import numpy as np

    src = Path(workdir) / "slowness.npy"
    out = Path(workdir) / "q.npy"
    np.save(src, np.ascontiguousarray(slowness, dtype=np.float64))
    cmd = [
        str(binary), "levelset",
        "--slowness", str(src),
        "--cell-size", repr(float(h)),
        "--goal", f"{goal[0]},{goal[1]}",
        "--out", str(out),
        "--order", str(order),
    ]
    if shutil.which("taskset"):
        cmd = ["taskset", "-c", "0"] + cmd
    best = float("inf")
    for _ in range(runs):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"rhplan failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
        ms = [float(line.split("=", 1)[1]) for line in proc.stdout.splitlines()
              if line.startswith("solve_ms=")]
        if not ms:
            sys.exit(f"rhplan printed no solve_ms= line:\n{proc.stdout}")
        best = min(best, ms[-1])
    q = np.load(out)
    if q.shape != slowness.shape:
        sys.exit(f"rhplan returned shape {q.shape}, expected {slowness.shape}")
    return best, q


def run_skfmm(phi, speed, h, runs):
    """scikit-fmm's order-2 travel time, `runs` times; returns (best ms, T)."""
    import skfmm

    best, t = float("inf"), None
    for _ in range(runs):
        start = time.perf_counter()
        t = skfmm.travel_time(phi, speed=speed, dx=h, order=2)
        best = min(best, (time.perf_counter() - start) * 1e3)
    return best, t


def run_eikonalfm(velocity, source, h, runs):
    """eikonalfm's order-2 fast marching from grid point `source`, `runs`
    times; returns (best ms, tau)."""
    import eikonalfm
    import numpy as np

    velocity = np.ascontiguousarray(velocity, dtype=np.float64)
    best, t = float("inf"), None
    for _ in range(runs):
        start = time.perf_counter()
        t = eikonalfm.fast_marching(velocity, tuple(source), (h, h), 2)
        best = min(best, (time.perf_counter() - start) * 1e3)
    return best, t


def centers(n, h):
    import numpy as np

    x = (np.arange(n) + 0.5) * h
    return np.meshgrid(x, x, indexing="ij")


def errors(q, ref, mask):
    """Max and mean |q − ref| over `mask`."""
    import numpy as np

    e = np.abs(q[mask] - ref[mask])
    return float(e.max()), float(e.mean())


def uniform_case(binary, n, runs, workdir):
    import numpy as np

    h = 1.0
    goal = (n // 2, n // 2)
    s, e = centers(n, h)
    dist = np.hypot(s - (goal[0] + 0.5) * h, e - (goal[1] + 0.5) * h)
    slowness = np.ones((n, n))
    rh_ms, q = run_rhplan(binary, slowness, h, goal, workdir, runs)
    sk_ms, t = run_skfmm(dist - R0 * h, 1.0 / slowness, h, runs)
    t = np.ma.filled(t, np.inf) + R0 * h
    ek_ms, tau = run_eikonalfm(1.0 / slowness, goal, h, runs)
    scored = (dist >= R0 * h) & np.isfinite(q) & np.isfinite(t) & np.isfinite(tau)
    return dict(case="uniform", n=n, rh_ms=rh_ms, sk_ms=sk_ms, ek_ms=ek_ms,
                rh_err=errors(q, dist, scored), sk_err=errors(t, dist, scored),
                ek_err=errors(tau, dist, scored))


def variable_slowness(n, h, goal_pos):
    """The variable case's slowness on an n×n grid of cell h (meters), the
    same field whatever h: smooth, flat near the goal, with obstacles."""
    import numpy as np

    extent = n * h
    s, e = centers(n, h)
    r = np.hypot(s - goal_pos[0], e - goal_pos[1])
    ramp = np.clip((r - 8.0) / 24.0, 0.0, 1.0)
    bump = ramp * ramp * (3.0 - 2.0 * ramp)  # exactly 0 within 8 m of the goal
    wave = np.sin(2 * np.pi * 3 * s / extent) * np.sin(2 * np.pi * 2 * e / extent + 0.7)
    slowness = 1.0 + 0.5 * wave * bump
    # Rectangles in meters on whole coarse (1 m) cells: [s0, s1) × [e0, e1).
    for s0, s1, e0, e1 in [(100, 700, 300, 340), (400, 440, 500, 950),
                           (700, 900, 150, 260), (200, 260, 620, 1000),
                           (820, 860, 400, 800)]:
        slowness[(s >= s0) & (s < s1) & (e >= e0) & (e < e1)] = np.inf
    return slowness


def variable_case(binary, runs, workdir, fine=5):
    import numpy as np

    n, h = 1024, 1.0
    goal = (300, 150)
    goal_pos = ((goal[0] + 0.5) * h, (goal[1] + 0.5) * h)
    slowness = variable_slowness(n, h, goal_pos)
    obstacle = ~np.isfinite(slowness)
    rh_ms, q = run_rhplan(binary, slowness, h, goal, workdir, runs)

    s, e = centers(n, h)
    dist = np.hypot(s - goal_pos[0], e - goal_pos[1])
    phi = np.ma.MaskedArray(dist - R0 * h, mask=obstacle)
    speed = 1.0 / np.where(obstacle, 1.0, slowness)
    sk_ms, t = run_skfmm(phi, speed, h, runs)
    # Time to the circle, plus the circle's radius at the source's slowness.
    t = np.ma.filled(t, np.inf) + R0 * h * slowness[goal]
    ek_ms, tau = run_eikonalfm(np.where(obstacle, 1e-12, speed), goal, h, runs)
    tau = np.where(obstacle, np.inf, tau)

    # The reference: rhplan on a grid `fine` times finer (odd, so the coarse
    # centers are fine centers: coarse (i, j) is fine (fine·i + fine//2, …)).
    hf = h / fine
    fine_goal = (fine * goal[0] + fine // 2, fine * goal[1] + fine // 2)
    fine_slowness = variable_slowness(n * fine, hf, goal_pos)
    _, qf = run_rhplan(binary, fine_slowness, hf, fine_goal, workdir, 1)
    del fine_slowness
    ref = qf[fine // 2::fine, fine // 2::fine].copy()
    del qf
    scored = (np.isfinite(q) & np.isfinite(t) & np.isfinite(tau) & np.isfinite(ref)
              & (dist >= R0 * h))
    return dict(case=f"variable+obstacles (ref {fine}x)", n=n, rh_ms=rh_ms, sk_ms=sk_ms,
                ek_ms=ek_ms, rh_err=errors(q, ref, scored), sk_err=errors(t, ref, scored),
                ek_err=errors(tau, ref, scored))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3, help="best of N runs (default 3)")
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    parser.add_argument("--sizes", default="1024,2048,4096",
                        help="uniform grid sizes, comma-separated (default 1024,2048,4096)")
    parser.add_argument("--skip-variable", action="store_true", help="leave out the variable case")
    args = parser.parse_args()
    ensure_venv()
    import numpy as np
    import skfmm
    from importlib.metadata import version

    binary = rhplan_binary()
    if not binary.exists():
        sys.exit(f"no rhplan binary at {binary}: run `cargo build --release` or set RHPLAN_BIN")
    pin_to_core0()
    print(f"rhplan {binary}; scikit-fmm {getattr(skfmm, '__version__', '?')}, "
          f"eikonalfm {version('eikonalfm')}, numpy {np.__version__}; best of {args.runs}; "
          "CPU 0 only")
    print(f"errors in cells (h = 1 m); scikit-fmm starts from a circle of r0 = {R0:g} h around "
          "the source, r0 added back; both scored outside that circle")

    sizes = [int(n) for n in args.sizes.split(",") if n]
    rows = []
    with tempfile.TemporaryDirectory(prefix="rhplan-fmm-") as workdir:
        for n in sizes:
            rows.append(uniform_case(binary, n, args.runs, workdir))
            print_row(rows[-1], header=len(rows) == 1)
        if not args.skip_variable:
            rows.append(variable_case(binary, args.runs, workdir))
            print_row(rows[-1], header=False)

    missed = []
    for r in rows:
        ratio = r["rh_ms"] / r["sk_ms"]
        if r["case"] == "uniform" and r["n"] in TIMED_SIZES and ratio > RATIO_TARGET:
            missed.append(f"{r['case']} {r['n']}: time ratio {ratio:.3f} > {RATIO_TARGET}")
        for what, k in (("max", 0), ("mean", 1)):
            if r["rh_err"][k] > r["sk_err"][k]:
                missed.append(f"{r['case']} {r['n']}: {what} error {r['rh_err'][k]:.4f} > "
                              f"scikit-fmm's {r['sk_err'][k]:.4f}")
    print("targets: " + ("all met" if not missed else "MISSED: " + "; ".join(missed)))
    if args.check and missed:
        sys.exit(1)


def print_row(r, header):
    if header:
        print(f"{'case':<31} {'n':>5} {'rhplan ms':>10} {'skfmm ms':>10} {'eikfm ms':>10} "
              f"{'rh/sk':>6} {'rh/ek':>6}  {'rhplan max/mean err':>20}  "
              f"{'skfmm max/mean err':>20}  {'eikonalfm max/mean err':>22}")
    rh, sk, ek = r["rh_err"], r["sk_err"], r["ek_err"]
    print(f"{r['case']:<31} {r['n']:>5} {r['rh_ms']:>10.1f} {r['sk_ms']:>10.1f} "
          f"{r['ek_ms']:>10.1f} {r['rh_ms'] / r['sk_ms']:>6.3f} {r['rh_ms'] / r['ek_ms']:>6.3f}  "
          f"{rh[0]:>9.4f} /{rh[1]:>8.4f}  {sk[0]:>9.4f} /{sk[1]:>8.4f}  "
          f"{ek[0]:>11.4f} /{ek[1]:>8.4f}", flush=True)


if __name__ == "__main__":
    main()
