"""The one mapping from a fiber (a fiber file, or a dataset's fiber record) to the discrete rod's material.

Why one: the rod (`controllers.rod3d`), the synthetic data, the physics loss and the structured predictor's initial θ
all need EI, ρA and μ of the same fiber; written separately they drifted apart (five mappings, each with its own
defaults). Every rod consumer calls `rod_material`.

Physics (a solid round section of diameter d, SI):
- bending stiffness EI = E · π d⁴ / 64;
- torsional stiffness GJ = G · J with G = E / (2 (1 + ν)) and J = π d⁴ / 32;
- axial stiffness EA = E · π d² / 4;
- mass per length ρA = ρ · π d² / 4;
- table friction μ: the file's Coulomb coefficient;
- stiffness-proportional (Rayleigh) damping c_K = damping_ratio × `DAMPING_S_PER_RATIO` (2 ms per unit ratio: the
  fiber file's damping ratio 1 gives c_K = 2e-3 s, the value the rod was tuned with).

A seeded trial's scales (`stiffness_scale` on E, `damping_scale` on the damping ratio) and an other friction or length
are arguments, so a drawn fiber maps the same way as the nominal one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from coiler.core.errors import DataError
from coiler.core.schemas import FiberConfig

DAMPING_S_PER_RATIO = 2e-3  # c_K (s) per unit damping ratio


@dataclass(frozen=True)
class RodMaterial:
    """A rod's material (SI). GJ, EA, the radius, the length and c_K are None where a fiber record does not give them
    (a recording that states EI and ρA only)."""

    bending_stiffness_nm2: float  # EI
    mass_per_length_kg_m: float  # ρA
    friction: float | None  # μ (None: the record does not say)
    torsional_stiffness_nm2: float | None = None  # GJ
    axial_stiffness_n: float | None = None  # EA
    damping_s: float | None = None  # c_K
    radius_m: float | None = None
    length_m: float | None = None


def rod_material(fiber: FiberConfig | Mapping, stiffness_scale: float = 1.0, friction: float | None = None,
                 damping_scale: float = 1.0, length_m: float | None = None, where: str = "fiber") -> RodMaterial:
    """The rod material of ``fiber`` (a `FiberConfig`, or a dataset's fiber dict with EI and ρA or E, ρ and d), with
    E × ``stiffness_scale``, the damping ratio × ``damping_scale`` and, if given, another ``friction`` / ``length_m``.

    A fiber record whose parameters are unknown (``"physical": "unknown"``) or incomplete is a one-line `DataError`:
    nothing falls back to another fiber's values.
    """
    if isinstance(fiber, FiberConfig):
        return RodMaterial(
            bending_stiffness_nm2=fiber.bending_stiffness_nm2 * stiffness_scale,
            mass_per_length_kg_m=fiber.mass_per_length_kg_m,
            friction=float(fiber.friction if friction is None else friction),
            torsional_stiffness_nm2=fiber.torsional_stiffness_nm2 * stiffness_scale,
            axial_stiffness_n=fiber.youngs_modulus_pa * fiber.area_m2 * stiffness_scale,
            damping_s=fiber.damping_ratio * damping_scale * DAMPING_S_PER_RATIO,
            radius_m=0.5 * fiber.diameter_m,
            length_m=float(fiber.length_m if length_m is None else length_m),
        )
    return _from_record(dict(fiber), stiffness_scale, friction, damping_scale, length_m, where)


def _from_record(rec: dict, stiffness_scale: float, friction: float | None, damping_scale: float,
                 length_m: float | None, where: str) -> RodMaterial:
    """A dataset's fiber dict: EI and ρA given directly (recordings, synthetic data), or E, ρ and the diameter."""
    if rec.get("physical") == "unknown":
        raise DataError(f"{where}: the physical parameters are unknown ('physical': 'unknown'); the physics needs "
                        "them: import the recordings with --fiber FILE (bending_stiffness_nm2, mass_per_length_kg_m), "
                        "or train the no_physics variant")
    dia = float(rec["diameter_m"]) if "diameter_m" in rec else None
    E = float(rec["youngs_modulus_pa"]) if "youngs_modulus_pa" in rec else None
    if "bending_stiffness_nm2" in rec and "mass_per_length_kg_m" in rec:
        ei, rho_a = float(rec["bending_stiffness_nm2"]), float(rec["mass_per_length_kg_m"])
    elif E is not None and dia is not None and "density_kg_m3" in rec:
        ei = E * (math.pi * dia**4 / 64.0)
        rho_a = float(rec["density_kg_m3"]) * (math.pi * dia**2 / 4.0)
    else:
        raise DataError(f"{where}: the rod needs bending_stiffness_nm2 and mass_per_length_kg_m, or "
                        f"youngs_modulus_pa, density_kg_m3 and diameter_m (have {', '.join(sorted(rec)) or 'none'})")
    if not (ei > 0 and rho_a > 0 and math.isfinite(ei) and math.isfinite(rho_a)):
        raise DataError(f"{where}: bending stiffness and mass per length must be positive, got EI = {ei}, ρA = {rho_a}")
    gj = ea = None
    if E is not None and dia is not None:
        ea = E * (math.pi * dia**2 / 4.0) * stiffness_scale
        if "poisson_ratio" in rec:
            gj = E / (2.0 * (1.0 + float(rec["poisson_ratio"]))) * 2.0 * (math.pi * dia**4 / 64.0) * stiffness_scale
    mu = friction if friction is not None else (float(rec["friction"]) if "friction" in rec else None)
    zeta = rec.get("damping_ratio")
    return RodMaterial(
        bending_stiffness_nm2=ei * stiffness_scale, mass_per_length_kg_m=rho_a, friction=mu,
        torsional_stiffness_nm2=gj, axial_stiffness_n=ea,
        damping_s=None if zeta is None else float(zeta) * damping_scale * DAMPING_S_PER_RATIO,
        radius_m=None if dia is None else 0.5 * dia,
        length_m=float(length_m) if length_m is not None else (float(rec["length_m"]) if "length_m" in rec else None))
