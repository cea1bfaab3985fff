"""`coiler validate <scene>`: run a fiber physics validation scene of the rig and print what it measured.

Scenes (sim_rig.validation): ``cantilever`` (tip-loaded clamped rod vs the large-deflection elastica), ``sag``
(self-weight), ``drag`` (held end dragged and pushed over the table), ``slide`` (Coulomb stick/slip of one segment),
``cost`` (CPU time of the fiber physics per step while its end circles over the table), ``convergence`` (drag-scene
markers against a finer chain: S = 30 at 960 Hz).
The fiber material comes from ``--fiber`` (a name under configs/fibers or a YAML path); ``--length`` overrides its
length. Figures in SI units; with --json one JSON object is the last stdout line.
"""

from __future__ import annotations

import argparse
import math

from coiler.core.checks import float_range, int_range
from coiler.core.config import load_named, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig, retag_length

SCENES = ("cantilever", "sag", "drag", "slide", "cost", "convergence")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", choices=SCENES, help="validation scene")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or YAML path (default fiber_0p6)")
    parser.add_argument("--length", type=float_range(), default=None, help="fiber length (m); overrides the fiber config")
    parser.add_argument("--alpha", type=float_range(0.0, 100.0), default=1.0, help="cantilever load alpha = P L^2 / EI (default 1)")
    parser.add_argument("--segments", type=int_range(), default=None, help="number of fiber segments (default: model default)")
    parser.add_argument("--hz", type=float_range(), default=None, help="physics rate (Hz) (default: model default)")
    parser.add_argument("--friction", type=float_range(), default=None, help="slide: fiber-table friction coefficient")
    parser.add_argument("--force-ratio", type=float_range(0.0, 100.0), default=1.5, help="slide: pushing force / (mu m g) (default 1.5)")
    parser.add_argument("--direction", type=float_range(-360.0, 360.0, unit="deg"), default=0.0, help="slide: push direction in the table plane (deg from the piece axis)")


def _fiber(args: argparse.Namespace) -> FiberConfig:
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    updates = {}
    if args.length is not None:  # the derived fiber's name says its new length (the name-length rule of FiberConfig)
        updates["length_m"] = args.length
        updates["name"] = retag_length(fiber.name, args.length)
    if args.friction is not None:
        updates["friction"] = args.friction
    if updates:
        fiber = validate(FiberConfig, {**fiber.model_dump(), **updates}, "command line (--length/--friction)")
    return fiber


def _model(args: argparse.Namespace):
    from sim_rig.fiber import FiberModelConfig

    updates = {}
    if args.segments is not None:
        updates["segments"] = args.segments
    if args.hz is not None:
        updates["physics_hz"] = args.hz
    return validate(FiberModelConfig, {**FiberModelConfig().model_dump(), **updates}, "command line (--segments/--hz)")


def run(args: argparse.Namespace) -> dict:
    fiber = _fiber(args)
    model = _model(args)
    from sim_rig import validation as V

    if args.scene == "cantilever":
        if not (math.isfinite(args.alpha) and args.alpha >= 0.0):
            raise ConfigError(f"command line: --alpha must be a finite number >= 0, got {args.alpha}")
        res = V.cantilever(fiber, model, args.alpha)
        xr, yr = V.elastica_tip_load(args.alpha)
        L = fiber.length_m
        err = math.hypot(res.tip_x_m - xr * L, res.tip_y_m - yr * L)
        return {
            "scene": "cantilever",
            "fiber": fiber.name,
            "length_m": L,
            "alpha": args.alpha,
            "segments": model.segments,
            "physics_hz": model.physics_hz,
            "tip_force_n": args.alpha * fiber.bending_stiffness_nm2 / L**2,
            **res.as_dict(),
            "elastica_tip_x_m": xr * L,
            "elastica_tip_y_m": yr * L,
            "linear_tip_y_m": -args.alpha * L / 3.0,
            "error_m": err,
            "error_pct_of_length": 100.0 * err / L,
        }
    if args.scene == "sag":
        res = V.sag(fiber, model)
        return {
            "scene": "sag",
            "fiber": fiber.name,
            "length_m": fiber.length_m,
            "beta": fiber.mass_per_length_kg_m * V.G_M_S2 * fiber.length_m**3 / fiber.bending_stiffness_nm2,
            "segments": model.segments,
            "physics_hz": model.physics_hz,
            **res.as_dict(),
        }
    if args.scene == "drag":
        return {"scene": "drag", "fiber": fiber.name, "segments": model.segments, "physics_hz": model.physics_hz, **V.drag(fiber, model).as_dict()}
    if args.scene == "convergence":
        return {"scene": "convergence", "fiber": fiber.name, **V.convergence(fiber, model).as_dict()}
    if args.scene == "cost":
        return {"scene": "cost", "fiber": fiber.name, "collision": model.collision, **V.step_cost(fiber, model).as_dict()}
    return {"scene": "slide", "fiber": fiber.name, "physics_hz": model.physics_hz, **V.slide(fiber, model, args.force_ratio, direction_deg=args.direction).as_dict()}
