"""Write the UR5 URDF (sim_rig/assets/ur5.urdf) from Universal Robots' published DH parameters (`coiler.core.ur5.UR5_DH`).

Run ``python -m sim_rig.make_urdf`` to regenerate the shipped file; `tests/test_ur5.py` checks the file on
disk equals what this script writes, so the two cannot drift.

Frames. Each URDF link ``link_i`` (i = 1..6) is the DH frame i-1 after the joint rotation Rz(θ_i); the next
joint's origin in it is the rest of the standard DH transform, Trans(a_i, 0, d_i)·Rx(α_i). So
``base_link`` *is* DH frame 0 (no 180° flip about z, unlike ROS' ur_description, whose ``base_link`` is the DH
base rotated by π about z), and ``flange`` is DH frame 6 (the UR "tool0": z out of the flange). The gripper is a
primitive on the flange; the TCP (fiber grip point) is ``tcp_offset_m`` in the flange frame, applied in code
(`sim_rig.ur5.UR5`), not baked into the URDF, so a changed TCP in configs/robot.yaml needs no new URDF.

Masses: UR5 technical specification / UR's published dynamics (base 4.0, shoulder 3.7, upper arm 8.393,
forearm 2.275, wrists 1.219, 1.219, 0.1879 kg); inertias of solid cylinders of the drawn size. Limits: ±2π on
every joint (UR5 spec), ±π on the elbow (the self-collision-free range usual in UR's ROS description),
180°/s, efforts 150/150/150/28/28/28 N·m. Shapes are cylinders and boxes only (cheap in TinyRenderer).
"""

from __future__ import annotations

import math
from pathlib import Path

from coiler.core.ur5 import UR5_DH

LINK_MASS_KG = (4.0, 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)  # base, link_1..link_6
POSITION_LIMIT_RAD = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
VELOCITY_LIMIT_RAD_S = (math.pi,) * 6
EFFORT_LIMIT_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
GRIPPER_MASS_KG = 0.25
#: The drawn gripper holds the fiber at (-GRIPPER_REACH_M, 0, GRIPPER_TCP_DEPTH_M) in the flange frame: this must be
#: configs/robot.yaml's tcp_offset_m (tests/test_ur5.py checks); the fingertips end 4 mm above the TCP.
GRIPPER_REACH_M = 0.10
GRIPPER_TCP_DEPTH_M = 0.10
#: Longest visual piece of a drawn arm tube (m), see `_link`.
MAX_VISUAL_PIECE_M = 0.11

ARM_RGBA = "0.72 0.74 0.78 1"
CAP_RGBA = "0.20 0.30 0.52 1"
GRIPPER_RGBA = "0.15 0.15 0.15 1"

ASSET = Path(__file__).resolve().parent / "assets" / "ur5.urdf"

# Real UR5 link offsets along the parallel joint axes (visual only; the DH model folds them into d4):
_SHOULDER_OFFSET_M = 0.13585
_ELBOW_OFFSET_M = -0.1197


def _f(x: float) -> str:
    return f"{x:.9g}"


def _cyl_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Solid cylinder about its centre, axis z: (ixx, iyy, izz)."""
    ixx = m * (3 * r * r + h * h) / 12.0
    return ixx, ixx, 0.5 * m * r * r


def _shape(kind: str, xyz: tuple[float, float, float], rpy: tuple[float, float, float], geom: str, rgba: str, name: str) -> str:
    return (
        f'    <{kind} name="{name}">\n'
        f'      <origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>\n'
        f"      <geometry>{geom}</geometry>\n"
        + (f'      <material name="{name}_mat"><color rgba="{rgba}"/></material>\n' if kind == "visual" else "")
        + f"    </{kind}>\n"
    )


def _cylinder(r: float, h: float) -> str:
    return f'<cylinder radius="{_f(r)}" length="{_f(h)}"/>'


def _box(sx: float, sy: float, sz: float) -> str:
    return f'<box size="{_f(sx)} {_f(sy)} {_f(sz)}"/>'


def _link(name: str, mass: float, com: tuple[float, float, float], inertia: tuple[float, float, float], parts: list[tuple]) -> str:
    """parts: (xyz, rpy, shape, rgba); shape ("cyl", r, h) or ("box", sx, sy, sz).

    A cylinder is drawn as a square prism (side 2r) cut into pieces of at most `MAX_VISUAL_PIECE_M` along its
    axis, and collides as a true cylinder: TinyRenderer's cost grows with the screen bounding box of each
    triangle, and a cylinder's long, thin side triangles made one 0.45 m arm tube cost ~45 ms per 640x480 frame
    (measured) against ~3 ms for the same tube as four short boxes.
    """
    body = [f'  <link name="{name}">\n']
    body.append(
        "    <inertial>\n"
        f'      <origin xyz="{" ".join(map(_f, com))}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(inertia[0])}" ixy="0" ixz="0" iyy="{_f(inertia[1])}" iyz="0" izz="{_f(inertia[2])}"/>\n'
        "    </inertial>\n"
    )
    for k, (xyz, rpy, size, rgba) in enumerate(_expand_visuals(parts)):
        body.append(_shape("visual", xyz, rpy, _box(*size), rgba, f"{name}_v{k}"))
    for k, (xyz, rpy, shape, rgba) in enumerate(parts):
        geom = _box(*shape[1:]) if shape[0] == "box" else _cylinder(shape[1], shape[2])
        body.append(_shape("collision", xyz, rpy, geom, rgba, f"{name}_c{k}"))
    body.append("  </link>\n")
    return "".join(body)


def _rpy_matrix(rpy: tuple[float, float, float]) -> list[list[float]]:
    """URDF rpy (fixed-axis x, y, z) as a rotation matrix Rz·Ry·Rx."""
    r, p_, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p_), math.sin(p_), math.cos(y), math.sin(y)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def _joint(name: str, kind: str, parent: str, child: str, xyz, rpy, index: int | None = None) -> str:
    s = (
        f'  <joint name="{name}" type="{kind}">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>\n'
    )
    if kind == "revolute":
        lim = POSITION_LIMIT_RAD[index]
        s += (
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(-lim)}" upper="{_f(lim)}" effort="{_f(EFFORT_LIMIT_NM[index])}" velocity="{_f(VELOCITY_LIMIT_RAD_S[index])}"/>\n'
            '    <dynamics damping="0.0" friction="0.0"/>\n'
        )
    return s + "  </joint>\n"


def _expand_visuals(parts: list[tuple]) -> list[tuple]:
    """Visual boxes (xyz, rpy, (sx, sy, sz), rgba) of a link's parts: cylinders become square prisms in pieces."""
    out = []
    for xyz, rpy, shape, rgba in parts:
        if shape[0] == "box":
            out.append((tuple(xyz), tuple(rpy), tuple(shape[1:]), rgba))
            continue
        r, h = shape[1], shape[2]
        n = max(1, math.ceil(h / MAX_VISUAL_PIECE_M - 1e-9))
        rot = _rpy_matrix(rpy)
        for i in range(n):
            off = (i + 0.5 - 0.5 * n) * h / n
            c = tuple(xyz[j] + rot[j][2] * off for j in range(3))
            out.append((c, tuple(rpy), (2 * r, 2 * r, h / n), rgba))
    return out


def visual_boxes() -> dict[str, list[tuple]]:
    """Per link name: its visual boxes (xyz, rpy, (sx, sy, sz) m, rgba string) in the URDF link frame."""
    return {name: _expand_visuals(parts) for name, parts in _parts().items()}


JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
LINK_NAMES = ("link_1", "link_2", "link_3", "link_4", "link_5", "link_6")


def _parts() -> dict[str, list]:
    """Drawn/collision parts per link: (xyz, rpy, ("cyl", r, h) | ("box", sx, sy, sz), rgba), URDF link frames."""
    d1, d4, d5, d6 = UR5_DH[0][0], UR5_DH[3][0], UR5_DH[4][0], UR5_DH[5][0]
    a2, a3 = UR5_DH[1][1], UR5_DH[2][1]
    along_x = (0.0, math.pi / 2, 0.0)
    z_up = (0.0, 0.0, 0.0)
    return {
        "base_link": [((0, 0, 0.02), z_up, ("cyl", 0.075, 0.04), CAP_RGBA)],
        # shoulder housing: from the base plate up to the shoulder axis
        "link_1": [((0, 0, 0.5 * (d1 - 0.04) + 0.04), z_up, ("cyl", 0.06, d1 - 0.04 + 0.06), ARM_RGBA)],
        # upper arm: joint housing on the shoulder axis + tube to the elbow, offset along the axis as on the real arm
        "link_2": [
            ((0, 0, 0.5 * _SHOULDER_OFFSET_M), z_up, ("cyl", 0.06, _SHOULDER_OFFSET_M + 0.06), CAP_RGBA),
            ((0.5 * a2, 0, _SHOULDER_OFFSET_M), along_x, ("cyl", 0.045, -a2), ARM_RGBA),
        ],
        "link_3": [
            ((0, 0, _SHOULDER_OFFSET_M + 0.5 * _ELBOW_OFFSET_M), z_up, ("cyl", 0.05, -_ELBOW_OFFSET_M + 0.08), CAP_RGBA),
            ((0.5 * a3, 0, _SHOULDER_OFFSET_M + _ELBOW_OFFSET_M), along_x, ("cyl", 0.038, -a3), ARM_RGBA),
        ],
        "link_4": [((0, 0, 0.5 * d4), z_up, ("cyl", 0.04, d4 + 0.02), CAP_RGBA)],
        "link_5": [((0, 0, 0.5 * d5), z_up, ("cyl", 0.04, d5 + 0.02), CAP_RGBA)],
        "link_6": [((0, 0, 0.5 * d6), z_up, ("cyl", 0.04, d6), ARM_RGBA)],
        # gripper on the flange (DH frame 6, z out of the flange = down when the tool points down): a short body,
        # a post at 3 cm, and two thin bars at 8-12 mm above the TCP carrying 8 mm jaws that straddle the fiber at
        # |y| >= 4.5 mm around the TCP at (-GRIPPER_REACH_M, 0, GRIPPER_TCP_DEPTH_M). Nothing of the gripper is
        # above the TCP higher than 12 mm, so the end marker (4 mm radius) at the TCP stays visible to an oblique
        # overhead camera, and the wrist stands GRIPPER_REACH_M beyond the fiber's end instead of over it.
        "flange": [
            ((0, 0, 0.02), z_up, ("cyl", 0.032, 0.04), GRIPPER_RGBA),
            ((-0.03, 0, 0.5 * (0.04 + GRIPPER_TCP_DEPTH_M - 0.008)), z_up, ("box", 0.02, 0.015, GRIPPER_TCP_DEPTH_M - 0.008 - 0.04), GRIPPER_RGBA),
            ((-0.5 * (0.04 + GRIPPER_REACH_M + 0.006), 0.006, GRIPPER_TCP_DEPTH_M - 0.01), z_up, ("box", GRIPPER_REACH_M + 0.006 - 0.04, 0.003, 0.004), GRIPPER_RGBA),
            ((-0.5 * (0.04 + GRIPPER_REACH_M + 0.006), -0.006, GRIPPER_TCP_DEPTH_M - 0.01), z_up, ("box", GRIPPER_REACH_M + 0.006 - 0.04, 0.003, 0.004), GRIPPER_RGBA),
            ((-GRIPPER_REACH_M, 0.006, GRIPPER_TCP_DEPTH_M - 0.008), z_up, ("box", 0.012, 0.003, 0.008), GRIPPER_RGBA),
            ((-GRIPPER_REACH_M, -0.006, GRIPPER_TCP_DEPTH_M - 0.008), z_up, ("box", 0.012, 0.003, 0.008), GRIPPER_RGBA),
        ],
    }


def urdf_text() -> str:
    """The UR5 URDF as a string (deterministic)."""
    d1, d4, d5, d6 = UR5_DH[0][0], UR5_DH[3][0], UR5_DH[4][0], UR5_DH[5][0]
    a2, a3 = UR5_DH[1][1], UR5_DH[2][1]
    parts = _parts()
    coms = {
        "base_link": (0, 0, 0.02),
        "link_1": (0, 0, 0.5 * d1),
        "link_2": (0.5 * a2, 0, _SHOULDER_OFFSET_M),
        "link_3": (0.5 * a3, 0, _SHOULDER_OFFSET_M + _ELBOW_OFFSET_M),
        "link_4": (0, 0, 0.5 * d4),
        "link_5": (0, 0, 0.5 * d5),
        "link_6": (0, 0, 0.5 * d6),
        # the flange link's centre of mass is its frame origin, so constraint frames given relative to the
        # centre of mass (PyBullet's convention) equal frames relative to the flange
        # (createConstraint's parent/child frames are relative to the centre of mass, not the joint frame)
        "flange": (0, 0, 0),
    }
    sizes = {  # (radius, length, axis along x?) for inertia
        "base_link": (0.075, 0.04, False),
        "link_1": (0.06, d1, False),
        "link_2": (0.045, -a2, True),
        "link_3": (0.038, -a3, True),
        "link_4": (0.04, d4, False),
        "link_5": (0.04, d5, False),
        "link_6": (0.04, d6, False),
        "flange": (0.032, 0.04, False),
    }
    masses = dict(zip(("base_link",) + LINK_NAMES, LINK_MASS_KG))
    masses["flange"] = GRIPPER_MASS_KG

    out = ['<?xml version="1.0"?>\n',
           "<!-- Generated by sim_rig/make_urdf.py from the UR5 DH parameters; do not edit by hand. -->\n",
           '<robot name="ur5_primitive">\n']
    for name in ("base_link",) + LINK_NAMES + ("flange",):
        r, h, along = sizes[name]
        ixx, iyy, izz = _cyl_inertia(masses[name], r, h)
        inertia = (izz, iyy, ixx) if along else (ixx, iyy, izz)
        out.append(_link(name, masses[name], coms[name], inertia, parts[name]))
    parents = ("base_link",) + LINK_NAMES
    prev_offset = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for i, (jname, child) in enumerate(zip(JOINT_NAMES, LINK_NAMES)):
        out.append(_joint(jname, "revolute", parents[i], child, prev_offset[0], prev_offset[1], index=i))
        d, a, alpha = UR5_DH[i]
        prev_offset = ((a, 0.0, d), (alpha, 0.0, 0.0))
    out.append(_joint("flange_fixed_joint", "fixed", "link_6", "flange", prev_offset[0], prev_offset[1]))
    out.append("</robot>\n")
    return "".join(out)


def main() -> None:
    ASSET.parent.mkdir(parents=True, exist_ok=True)
    ASSET.write_text(urdf_text(), encoding="utf-8")
    print(f"wrote {ASSET}")


if __name__ == "__main__":
    main()
