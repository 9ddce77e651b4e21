"""The tables of docs/PERFORMANCE.md from the outputs scripts/performance.sh wrote in OUT.

    python3 scripts/performance_tables.py OUT

Each area whose outputs are there is printed as Markdown; the others are left out.
"""
import glob
import json
import os
import re
import sys

out = sys.argv[1]


def load(name):
    path = os.path.join(out, name)
    return json.load(open(path)) if os.path.exists(path) else None


def table(head, rows):
    print("\n| " + " | ".join(head) + " |")
    print("| " + " | ".join("---" for _ in head) + " |")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")


def band_start(band):
    return float(band.split("-")[0])


def num(v, fmt="{:.4f}"):
    return "none" if v is None else fmt.format(v)


machine = dict(line.strip().split("=", 1) for line in open(os.path.join(out, "machine.txt")))
print(f"Machine: {machine['cpu']}, {machine['cores']} cores, {machine['memory_gib']} GiB; "
      f"{machine['date']}, commit {machine['commit']}")

if d := load("physics.json"):
    print("\n## Physics")
    table(["scene", "bodies / geoms", "physics steps/s", "loop steps/s", "real-time factor"],
          [[n, f"{s['bodies']} / {s['geoms']}", f"{s['physics_steps_per_s']:,.0f}",
            f"{s['loop_steps_per_s']:,.0f}", f"{s['realtime_factor']:.0f}×"] for n, s in d.items()])

if d := load("sensors.json"):
    print("\n## Sensors")
    table(["scene", "render setup", "first frame", "render fps", "capture fps",
           "rays/s one core (bvh)", "rays/s two cores (bvh)", "rays/s one core (mj_ray)"],
          [[n, f"{s['render_setup_ms']:.0f} ms", f"{s['render_first_frame_ms']:.0f} ms",
            f"{s['render_fps']:.0f}", f"{s['capture_fps']:.0f}",
            f"{s['bvh']['rays_per_s_one_core'] / 1e6:.1f} M",
            f"{s['bvh']['rays_per_s_all_cores'] / 1e6:.1f} M",
            f"{s['mujoco']['rays_per_s_one_core'] / 1e6:.1f} M"] for n, s in d.items()])

runs = sorted(glob.glob(os.path.join(out, "run", "*", "timing.json")))
if runs:
    print("\n## Scenarios")
    rows = []
    for t in runs:
        folder = os.path.dirname(t)
        name = os.path.basename(folder)
        timing, score = json.load(open(t)), json.load(open(os.path.join(folder, "score.json")))
        text = open(f"scenes/{name}.toml").read()
        detector = ("learned" if 'kind = "learned"' in text else "oracle") if "tracker" in score else "none"
        rows.append([name, f"{score['sim_seconds']:.0f} s", detector, f"{timing['wall_seconds']:.1f} s",
                     f"{timing['realtime_factor']:.2f}×"])
    table(["scenario", "simulated", "detector", "wall", "real-time factor"], rows)

loops = sorted(glob.glob(os.path.join(out, "loop-*.json")))
if loops:
    print("\n## Closed loop")
    rows = []
    for f in loops:
        d = json.load(open(f))
        st = d["stage_share"]
        busy = d.get("detector_busy_fraction")
        rows.append([f"{d['scenario']} ({d['detector']}, seed {d['seed']})", f"{d['realtime_factor']:.2f}×",
                     f"{d['first_second_wall_s']:.2f} s"]
                    + [f"{100 * st[k]:.1f} %" for k in ["render", "stereo", "ray_casting", "detector", "tracker", "physics"]]
                    + ["" if busy is None else f"{100 * busy:.0f} %"])
    table(["scenario", "real-time factor", "first second", "render", "stereo", "ray casting",
           "detector (wait)", "tracker", "physics", "detector busy"], rows)

tracks = sorted(glob.glob(os.path.join(out, "tracker-*.json")))
if tracks:
    print("\n## The tracker alone")
    rows = []
    for f in tracks:
        d = json.load(open(f))
        rows.append([d["scenario"], f"{d['lidar_frames']} × {d['repeats']}", f"{d['points_per_frame']:.0f}",
                     f"{d['update_us_p50']:.0f} µs", f"{d['update_us_p99']:.0f} µs",
                     f"{d['best_of_repeats_us_p50']:.0f} µs", f"{d['best_of_repeats_us_p99']:.0f} µs",
                     f"{d['fixed_work_us_p99']:.0f} µs"])
    table(["tape", "updates × replays", "points a frame", "p50", "p99", "best-of-replays p50",
           "best-of-replays p99", "fixed work p99"], rows)

scores = sorted(f for f in glob.glob(os.path.join(out, "score-*.json")) if not re.search(r"-(paper|late)\.json$", f))
if scores:
    print("\n## Tracking accuracy")
    rows = []
    for f in scores:
        name = os.path.basename(f)[len("score-"):-len(".json")]
        t, p, l = (json.load(open(f.replace(".json", s)))["tracker"] for s in [".json", "-paper.json", "-late.json"])
        scenario = name.replace("ci_", "ci/")
        text = open(f"scenes/{scenario}.toml").read()
        rows.append([scenario, "learned" if 'kind = "learned"' in text else "oracle",
                     f"{num(t['rmse_3d_m'])} / {num(p['rmse_3d_m'])} / {num(l['rmse_3d_m'])}",
                     f"{num(t['p95_error_m'])} / {num(p['p95_error_m'])}",
                     f"{t['false_lock_fraction']:.3f} / {p['false_lock_fraction']:.3f}",
                     f"{t['locked_fraction']:.3f} / {p['locked_fraction']:.3f}"])
    table(["scenario", "detector", "3D RMSE, m: tandem / paper / latency-aware", "p95, m: tandem / paper",
           "false locks: tandem / paper", "locked: tandem / paper"], rows)

if (s := load("stress.json")) is not None:
    print("\n## Stress suite")
    rows = []
    for name, d in [("tandem's", s), ("the paper's", load("stress-paper.json"))]:
        if d is None:
            continue
        r = d["results"]
        rows.append([name, f"{d['flights_with_false_locks']} of {d['flights']}", f"{d['worst_false_lock_fraction']:.3f}",
                     f"{sum(x['locked_fraction'] for x in r) / len(r):.3f}",
                     f"{sum(x['in_view_fraction'] for x in r) / len(r):.3f}", num(d["median_rmse_within_5m"])])
    table(["tracker", "flights with a false lock", "worst false-lock share", "mean locked share",
           "mean in-view share", "median RMSE within 5 m, m"], rows)

if d := load("detector.json"):
    print("\n## Detector")
    rows = []
    for s in d:
        bands = s.get("ap50_by_distance", {})
        scenes = s.get("ap50_by_scene", {})
        rows.append([s["input_size"], f"{s['ap50']:.3f}", f"{s['precision']:.3f}", f"{s['recall']:.3f}", f"{s['fps']:.0f}"]
                    + [num(bands[b]["ap50"], "{:.3f}") for b in sorted(bands, key=band_start)]
                    + [num(scenes[c]["ap50"], "{:.3f}") for c in sorted(scenes)])
    first = d[0]
    table(["input", "AP50", "precision", "recall", "fps (one core)"]
          + sorted(first.get("ap50_by_distance", {}), key=band_start) + sorted(first.get("ap50_by_scene", {})), rows)

# scene-MODEL-heldout-NAME.json: each shipped model in each held-out scene.
scene_runs = sorted((m.group(2), m.group(1), m.group(0)) for f in os.listdir(out)
                    if (m := re.fullmatch(r"scene-([^-]+)-heldout-(.+)\.json", f)))
if scene_runs:
    print("\n## The learned detector in scenes it was not trained in (416, gate 0.9)")
    rows = []
    for name, model, f in scene_runs:
        s = load(f)[0]
        about = os.path.join(out, "scenes", name + ".txt")
        drawn = open(about).read().split(": ", 1)[1].strip() if os.path.exists(about) else "shipped, held out"
        bands = s["ap50_by_distance"]
        rows.append([name, drawn, model, f"{s['ap50']:.3f}", f"{s['precision']:.3f}", f"{s['recall']:.3f}",
                     f"{s['false_positives_per_image']:.3f}", num(bands["7-12m"]["ap50"], "{:.3f}"), f"{s['fps']:.0f}"])
    table(["scene", "drawn", "model", "AP50", "precision", "recall", "false positives / image", "AP50 7-12 m",
           "fps (one core)"], rows)

if os.path.exists(os.path.join(out, "bag.bytes")):
    print("\n## ROS 2 bags")
    run_t, track_t = (open(os.path.join(out, f)).read().split() for f in ["bag-run.time", "bag-track.time"])
    live = json.load(open(os.path.join(out, "bag-run", "score.json")))["tracker"]
    back = json.load(open(os.path.join(out, "bag-track", "score.json")))["tracker"]
    mb = int(open(os.path.join(out, "bag.bytes")).read()) / 1e6
    table(["command", "wall", "peak RSS", "file"],
          [["tandem run scenes/outdoor_follow.toml --mcap FILE", f"{float(run_t[0]):.1f} s", f"{int(run_t[1]) / 1024:.0f} MB", f"{mb:.0f} MB"],
           ["tandem track FILE", f"{float(track_t[0]):.1f} s", f"{int(track_t[1]) / 1024:.0f} MB", ""]])
    print(f"\nThe bag's tracker score equals the live run's: {live == back}.")

if d := load("calibrate.json"):
    print("\n## Calibration")
    wall = open(os.path.join(out, "calibrate.time")).read().split()[0]
    print(f"\n{d['poses_used']} of {d['poses_used'] + d['poses_rejected']} board poses, {d['rotation_error_deg']:.3f}° and "
          f"{1000 * d['translation_error_m']:.1f} mm from the truth, reprojection RMSE {d['reprojection_rmse_px']:.3f} px, {float(wall):.1f} s wall.")

if d := load("budget.json"):
    print(f"\n## Error budget ({d['scenario']})")
    base = d["variants"][0]["rmse_3d_m"]
    table(["variant", "3D RMSE, m", "against all on"],
          [[v["variant"], num(v["rmse_3d_m"]), "" if v["rmse_3d_m"] is None else f"{100 * (v['rmse_3d_m'] / base - 1):+.0f} %"]
           for v in d["variants"]])
