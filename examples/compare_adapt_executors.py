"""Thread vs process executor of `--adapt online` on the same trials (pignn, case1 rebuilt on fiber_0p6_soft):
tick_compute_ms_p99 / tick_decision_ms_p99 and the largest ctrl_adapt_ms per trial, one JSON line per trial (timings
of this machine under its load: the load average is in each line), and whether thread and process gave the same twists.

    python examples/compare_adapt_executors.py SEEDS DURATION_S MODES [realtime]
    e.g. python examples/compare_adapt_executors.py 0,1 20 none,thread,process,process:5 realtime
    (none: no adaptation; process:N: the process executor at worker_nice N)
"""
import json
import os
import sys
import tempfile
from pathlib import Path

import yaml


def main():
    import coiler.online_adapt as oa
    from coiler.core.config import config_root
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, run_trial

    seeds = [int(s) for s in sys.argv[1].split(",")]
    duration = float(sys.argv[2])
    modes = sys.argv[3].split(",")
    realtime = len(sys.argv) > 4 and sys.argv[4] == "realtime"
    tmp = Path(tempfile.mkdtemp(prefix="cmp_exec_"))
    body = yaml.safe_load((config_root() / "tasks" / "case1.yaml").read_text())
    body.update(name="case1_fiber_0p6_soft", fiber="fiber_0p6_soft")
    (tmp / "task.yaml").write_text(yaml.safe_dump(body))
    task = load_task(str(tmp / "task.yaml"))
    base = oa.load_config()
    out = []
    pooled: dict[str, list] = {m: [] for m in modes}
    for seed in seeds:
        twists = {}
        for mode in modes:
            adapt = None if mode == "none" else "online"
            if adapt:
                executor, _, nice = mode.partition(":")  # "process:5": the process executor at worker_nice 5
                cfg = base.model_copy(update={"executor": executor, **({"worker_nice": int(nice)} if nice else {})})
                oa.load_config = lambda path=None, cfg=cfg: cfg
            load0 = os.getloadavg()[0]
            s = run_trial(task, TrialOptions(controller="pignn", seed=seed, runs_root=tmp / mode, duration_s=duration, adapt=adapt,
                                                 realtime=realtime))
            ticks = [json.loads(l) for l in Path(s["run_dir"], "ticks.jsonl").read_text().splitlines()]
            twists[mode] = [t["twist"] for t in ticks]
            pooled[mode] += [(t["compute_ms"], t["timings_ms"]["perceive"] + t["timings_ms"]["control"]) for t in ticks]
            adapt_ms = sorted(t["timings_ms"].get("ctrl_adapt_ms", 0.0) for t in ticks)
            row = {"seed": seed, "mode": mode, "realtime": realtime, "tick_compute_ms_p99": s["tick_compute_ms_p99"],
                   "tick_decision_ms_p99": s.get("tick_decision_ms_p99"), "overruns": s["overruns"],
                   "task_error_cm": s["task_error_cm"], "ticks": len(ticks), "ctrl_adapt_ms_max": adapt_ms[-1] if adapt_ms else None,
                   "load_avg_1min_start": load0, "load_avg_1min_end": os.getloadavg()[0]}
            if "adapt" in s:
                a = s["adapt"]
                row.update({k: a.get(k) for k in ("executor", "updates", "rejected", "job_ms_max", "join_wait_ms_max",
                                                   "module_load_ms_max")})
            print(json.dumps(row), flush=True)
            out.append(row)
        adapted = [m for m in modes if m != "none"]
        if len(adapted) > 1:  # every executor must give the same trial
            print(json.dumps({"seed": seed, "executors_same_twists": all(twists[m] == twists[adapted[0]] for m in adapted)}),
                  flush=True)

    import numpy as np

    for mode, rows in pooled.items():
        c = np.asarray(rows)
        print(json.dumps({"pooled": mode, "ticks": len(c), "compute_ms_p50": float(np.percentile(c[:, 0], 50)),
                          "compute_ms_p99": float(np.percentile(c[:, 0], 99)), "compute_ms_max": float(c[:, 0].max()),
                          "decision_ms_p99": float(np.percentile(c[:, 1], 99)), "decision_ms_max": float(c[:, 1].max()),
                          "ticks_over_50ms": int((c[:, 0] > 50).sum())}), flush=True)


if __name__ == "__main__":
    main()
