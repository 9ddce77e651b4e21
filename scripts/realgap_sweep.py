#!/usr/bin/env python3
"""The spread of `tandem realgap` over the truth chain's unsourced values.

The marker frames' offsets of the authors' rig and drone have no published value
(sim/src/mocap.rs), so they are drawn, seeded, from a plausible range and the replay is compared
with the log for each draw; the table shows the spread of the outcomes, never a fit to the log.

    python3 scripts/realgap_sweep.py --draws 8 --seed 44 [-- --config scenes/overlays/paper_tracker.toml]

Ranges: the rig's marker origin within ±5 cm of the LiDAR's per axis (the Avia is 91 × 61 × 65 mm
and the D435i 90 × 25 × 25 mm; the markers sit on the frame holding them), its axes within ±3°;
the drone's marker origin within ±2 cm across and 0–6 cm above its centre (markers on the F330's
top plate). Writes runs/realgap_sweep/draw_K/ and prints one line per draw and the range of each.
"""
import argparse
import json
import random
import subprocess
import sys
from pathlib import Path


def draw(rng):
    u = rng.uniform
    return {
        "mocap.head_offset_m": [round(u(-0.05, 0.05), 4) for _ in range(3)],
        "mocap.head_rpy_deg": [round(u(-3.0, 3.0), 3) for _ in range(3)],
        "mocap.drone_offset_m": [round(u(-0.02, 0.02), 4), round(u(-0.02, 0.02), 4), round(u(0.0, 0.06), 4)],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--seed", type=int, default=44)
    ap.add_argument("--scenario", default="scenes/indoor_replay.toml")
    ap.add_argument("--out", default="runs/realgap_sweep")
    ap.add_argument("--tandem", default="./target/release/tandem")
    ap.add_argument("rest", nargs="*", help="more realgap arguments, after --")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    keys = ["rmse_3d_m", "median_3d_m", "false_lock_share"]
    rows = []
    for k in range(a.draws):
        values = draw(rng)
        sets = [x for key, v in values.items() for x in ("--set", f"{key}={json.dumps(v)}")]
        out = Path(a.out) / f"draw_{k}"
        cmd = [a.tandem, "realgap", a.scenario, *sets, *a.rest, "--out", str(out)]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            sys.exit(f"draw {k}: {' '.join(cmd)}\n{run.stderr}")
        r = json.loads((out / "realgap.json").read_text())
        s, log = r["replay_error"], r["log_error"]
        med = s["median_abs_xyz_m"]
        ac10 = s["autocorrelation"][1]["xyz"]
        rows.append([s[x] for x in keys] + med + ac10)
        print(f"draw {k}: {json.dumps(values)}  3D RMSE {s['rmse_3d_m']:.3f} m, median |e| "
              f"{med[0]:.3f}/{med[1]:.3f}/{med[2]:.3f} m, autocorrelation 10 rows "
              + "/".join("–" if v is None else f"{v:.2f}" for v in ac10)
              + f", false locks {s['false_lock_share']:.3f}", flush=True)
    names = keys + ["median_abs_x_m", "median_abs_y_m", "median_abs_z_m", "ac10_x", "ac10_y", "ac10_z"]
    logv = [log[x] for x in keys] + log["median_abs_xyz_m"] + log["autocorrelation"][1]["xyz"]
    print(f"{'':<18} {'min':>7} {'max':>7} {'log':>7}")
    for i, n in enumerate(names):
        vals = [r[i] for r in rows if r[i] is not None]
        print(f"{n:<18} {min(vals):>7.3f} {max(vals):>7.3f} {logv[i]:>7.3f}")


if __name__ == "__main__":
    main()
