"""Thread vs process executor on the same trials: tick_compute_ms_p99 / tick_decision_ms_p99 (this machine, its load)."""
import json, os, sys, tempfile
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
    tmp = Path(tempfile.mkdtemp(prefix="cmp_exec_"))
    body = yaml.safe_load((config_root() / "tasks" / "case1.yaml").read_text())
    body.update(name="case1_fiber_0p6_soft", fiber="fiber_0p6_soft")
    (tmp / "task.yaml").write_text(yaml.safe_dump(body))
    task = load_task(str(tmp / "task.yaml"))
    base = oa.load_config()
    out = []
    for seed in seeds:
        twists = {}
        for mode in modes:
            adapt = None if mode == "none" else "online"
            if adapt:
                cfg = base.model_copy(update={"executor": mode})
                oa.load_config = lambda path=None, cfg=cfg: cfg
            load0 = os.getloadavg()[0]
            s = run_trial(task, TrialOptions(controller="pignn", seed=seed, runs_root=tmp / mode, duration_s=duration, adapt=adapt))
            ticks = [json.loads(l) for l in Path(s["run_dir"], "ticks.jsonl").read_text().splitlines()]
            twists[mode] = [t["twist"] for t in ticks]
            adapt_ms = sorted(t["timings_ms"].get("ctrl_adapt_ms", 0.0) for t in ticks)
            row = {"seed": seed, "mode": mode, "tick_compute_ms_p99": s["tick_compute_ms_p99"],
                   "tick_decision_ms_p99": s.get("tick_decision_ms_p99"), "overruns": s["overruns"],
                   "task_error_cm": s["task_error_cm"], "ticks": len(ticks), "ctrl_adapt_ms_max": adapt_ms[-1] if adapt_ms else None,
                   "load_avg_1min_start": load0, "load_avg_1min_end": os.getloadavg()[0]}
            if "adapt" in s:
                a = s["adapt"]
                row.update({k: a.get(k) for k in ("executor", "updates", "rejected", "job_ms_max", "join_wait_ms_max",
                                                   "module_load_ms_max")})
            print(json.dumps(row), flush=True)
            out.append(row)
        if "thread" in twists and "process" in twists:
            print(json.dumps({"seed": seed, "thread_vs_process_same_twists": twists["thread"] == twists["process"]}), flush=True)

if __name__ == "__main__":
    main()
