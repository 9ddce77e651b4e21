"""tandem's Ray executor: `tandem tune --executor ray` starts this in the Ray virtual environment
(`make ray-env`) and hands it its runs; each run is a `tandem score` process in a Ray task on
whichever worker the cluster picks (the same tandem path and working folder on every machine).

Protocol, one JSON object a line: tandem writes {"jobs": [{"id": N, "args": [...]}, ...]}; this
answers {"id", "code", "stdout", "stderr"} for each job as it finishes, or {"id", "error"} when Ray
lost the task (its worker or node died). A task is never retried: a run that dies fails its trial.
"""
import argparse
import json
import os
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--tandem", required=True)
    ap.add_argument("--cwd", required=True)
    ap.add_argument("--cpus-per-run", type=float, default=1.0)
    ap.add_argument("--forward", action="append", default=[], help="environment variable prefixes the runs get from here")
    a = ap.parse_args()

    # The protocol keeps the original stdout; whatever Ray prints (the raylet's notices of a dead
    # worker among them) goes to stderr, tandem's ray.log.
    global PROTOCOL
    PROTOCOL = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    import ray

    ray.init(address=a.address, logging_level="ERROR", log_to_driver=False)
    env = {k: v for k, v in os.environ.items() if k.startswith(tuple(a.forward))}

    @ray.remote(max_retries=0)
    def score(tandem, cwd, env, args):
        p = subprocess.run([tandem, *args], cwd=cwd, env={**os.environ, **env}, capture_output=True, text=True)
        return p.returncode, p.stdout, p.stderr

    task = score.options(num_cpus=a.cpus_per_run)
    say({"ready": True, "cpus": ray.cluster_resources().get("CPU", 0)})
    for line in sys.stdin:
        if not line.strip():
            break
        jobs = json.loads(line)["jobs"]
        ids = {task.remote(a.tandem, a.cwd, env, j["args"]): j["id"] for j in jobs}
        pending = list(ids)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    code, out, err = ray.get(ref)
                    say({"id": ids[ref], "code": code, "stdout": out, "stderr": err})
                except ray.exceptions.RayError as e:
                    say({"id": ids[ref], "error": f"{type(e).__name__}: {e}"})


PROTOCOL = None


def say(message):
    PROTOCOL.write(json.dumps(message) + "\n")
    PROTOCOL.flush()


if __name__ == "__main__":
    main()
