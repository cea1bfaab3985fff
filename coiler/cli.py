"""The `coiler` command line.

Each sub-command lives in its own module under `coiler.commands` (top-level verbs) or `coiler.bench`
(`coiler bench <name>`), exposing ``add_arguments(parser)`` and ``run(args) -> dict | None``. A returned
dict is the command's figures: printed as text, and with ``--json`` as exactly one JSON object on the
last stdout line. User mistakes (`CoilerError`, argparse's complaints included) print one line on stderr and exit
with code 2: numbers and output paths are checked while parsing (`coiler.core.checks`), before anything is built.
Exit code 1: a trial failed (`coiler run` did not succeed, a trial of `coiler trials` crashed).
SIGINT exits with 130 and SIGTERM with 143 (both raised as exceptions inside the command, so a trial brakes the arm and
writes its run folder).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from types import ModuleType

from coiler.core.errors import CoilerError, UsageError
from coiler.interrupts import Interrupted, interrupt_exit_code, signals_as_exceptions
from coiler.report import emit

# (name, module, one-line help). A module that does not exist yet is simply not offered.
COMMANDS: list[tuple[str, str, str]] = [
    ("run", "coiler.commands.run", "run one headless coiling trial on a task"),
    ("trials", "coiler.commands.trials", "run a batch of seeded trials: ours beside every baseline"),
    ("report", "coiler.commands.report", "rebuild a batch folder's table from its finished trials"),
    ("validate", "coiler.commands.validate", "validate the rig's fiber physics against analytic references"),
    ("demo", "coiler.commands.demo", "a short rig demo: the arm drags the fiber, frames and a plot are written"),
    ("calibrate", "coiler.commands.calibrate", "estimate the camera pose from a calibration board image"),
    ("make-task", "coiler.commands.make_task", "make a feasible task by driving the rig along a gripper path"),
    ("collect", "coiler.commands.collect", "collect a training dataset from the rig"),
    ("import", "coiler.commands.import_data", "import real marker recordings (.npz) as a dataset"),
    ("train", "coiler.commands.train", "train the PIGNN predictor"),
    ("eval-model", "coiler.commands.eval_model", "evaluate predictors on a dataset's test split"),
    ("fit-fkm", "coiler.commands.fit_fkm", "fit the FKM + MPC baseline's constant Jacobian to a dataset"),
    ("adapt", "coiler.commands.adapt", "fine-tune a predictor to a new fiber from a short recording (data + physics loss)"),
    ("export", "coiler.commands.export", "export a trained predictor to TorchScript and torch.export"),
    ("models", "coiler.commands.models", "list the model files a models folder offers and what each fits"),
    ("view", "coiler.commands.view", "open a run's Rerun recording (run.rrd from coiler run --rerun)"),
]
BENCHES: list[tuple[str, str, str]] = [
    ("rig", "coiler.bench.rig", "rig real-time factor and render time"),
    ("perception", "coiler.bench.perception", "keypoint detection accuracy and speed against ground truth"),
    ("predictor", "coiler.bench.predictor", "TorchScript predictor forward / Jacobian latency"),
    ("variants", "coiler.bench.variants", "pignn, no_physics and structured side by side: test-split errors, mean ± std over seeds"),
    ("deform", "coiler.bench.deform", "the DEFORM cables: every variant trained per cable, scored on held-out recordings (deform_l1_cm), mean ± std over seeds"),
    ("rod3d", "coiler.bench.rod3d", "the two-arm cell's 3D rod predictor: predict / Jacobian latency (and --rig-ticks accuracy)"),
    ("planar-physical", "coiler.bench.planar_physical", "the planar cell's physical predictors against the planar rig, one tick at a time"),
    ("mpc", "coiler.bench.mpc", "MPC solve time"),
    ("jacobian", "coiler.bench.jacobian", "every model's Jacobian against the rig's finite-difference Jacobian at states of the suites' trials"),
    ("loop", "coiler.bench.loop", "closed-loop trials on case1 and case4 with the shipped models"),
    ("latency", "coiler.bench.latency", "tick decision / compute latency per controller and stage over seeded trials (--load N: under load)"),
    ("trials", "coiler.bench.trials", "batch wall time with 1 and 2 workers, and a SIGKILL + resume"),
    ("adapt", "coiler.bench.adapt", "10-step error after adapting to untrained fibers with 0/10/30/100 s of data, per start"),
    ("crashes", "coiler.bench.crashes", "a batch clean and with injected crashes (exceptions, a SIGKILLed worker): crashes are rows"),
    ("soak", "coiler.bench.soak", "many trials in one worker process: memory, descriptors, threads, PyBullet clients, trial time stay flat"),
    ("faults", "coiler.bench.faults", "closed-loop trials clean and under a standard fault mix: successes kept, limit exceedances, crashes"),
    ("adapt-online", "coiler.bench.adapt_online", "closed-loop trials on untrained fibers: pignn, pignn --adapt online, gnn_online_residual"),
]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a `UsageError` (one line, exit 2) instead of usage text + SystemExit."""

    def error(self, message: str):  # noqa: D401 — argparse's hook
        where = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        raise UsageError(f"{where}: {message}" if where else message)


def _available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _add(sub: argparse._SubParsersAction, name: str, module: str, help_: str) -> None:
    parser = sub.add_parser(name, help=help_, description=help_)
    parser.set_defaults(_module=module)
    mod: ModuleType = importlib.import_module(module)
    mod.add_arguments(parser)
    if not any(a.dest == "json" for a in parser._actions):
        parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="coiler", description="Robotic fiber coiling: PIGNN + MPC on a UR5 (simulated or real).")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    sub.required = True
    for name, module, help_ in COMMANDS:
        if _available(module):
            _add(sub, name, module, help_)
    benches = [(n, m, h) for n, m, h in BENCHES if _available(m)]
    if benches:
        bench = sub.add_parser("bench", help="benchmarks that print figures", description="benchmarks that print figures")
        bench_sub = bench.add_subparsers(dest="bench", metavar="<bench>")
        bench_sub.required = True
        for name, module, help_ in benches:
            _add(bench_sub, name, module, help_)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with signals_as_exceptions():
            result = importlib.import_module(args._module).run(args)
    except CoilerError as err:
        print(f"coiler: error: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Interrupted) as err:
        code = interrupt_exit_code(err)
        print(f"coiler: interrupted ({'SIGTERM' if code == 143 else 'SIGINT'})", file=sys.stderr)
        return code
    if isinstance(result, dict):
        emit(result, as_json=getattr(args, "json", False))
        if result.get("success") is False and getattr(args, "_fail_on_unsuccessful", False):
            return 1
        if result.get("trials_crashed") and getattr(args, "_fail_on_crashes", False):  # coiler trials
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
