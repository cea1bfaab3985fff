"""The reel in the PyBullet world: a static vertical cylinder on the table that the fiber touches (and the camera sees).

The configuration is `coiler.core.reel.ReelConfig`. A rig with a reel (`with_reel`) also gives the fiber self-contact
(every segment a collision capsule, non-adjacent segments colliding) so that a second turn lies beside the first
instead of through it, and the most segments the rig takes (`ReelConfig.fiber_segments`), so that the straight segments
follow the cylinder closely. Friction: Bullet multiplies the coefficients of the two bodies; `add_reel` sets the
reel's so that the product with the fiber's link coefficient is the reel's configured fiber-reel coefficient.
"""

from __future__ import annotations

import pybullet as p

from coiler.core.reel import ReelConfig
from sim_rig.config import RigConfig


def with_reel(rig: RigConfig, reel: ReelConfig | None) -> RigConfig:
    """``rig`` with ``reel`` on its table (None: unchanged) and the fiber model a reel needs (self-contact, segments)."""
    if reel is None:
        return rig
    model = rig.fiber_model.model_copy(update={"contact_every": 1, "self_collision": True, "segments": reel.fiber_segments})
    return rig.model_copy(update={"reel": reel, "fiber_model": model})


def add_reel(client: int, reel: ReelConfig, fiber_link_friction: float) -> int:
    """The reel as a static cylinder standing on the table top; returns its body id.

    ``fiber_link_friction``: the Bullet coefficient of the fiber's links (the fiber's μ over the table's coefficient).
    Sets the world's contact ERP to ``reel.contact_erp`` (without it the fiber, pulled taut, sinks through the reel).
    """
    p.setPhysicsEngineParameter(contactERP=reel.contact_erp, physicsClientId=client)
    r, h = reel.radius_m, reel.height_m
    col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=list(reel.rgba), physicsClientId=client)
    body = p.createMultiBody(0.0, col, vis, basePosition=[reel.center_m[0], reel.center_m[1], 0.5 * h], physicsClientId=client)
    mu = reel.friction / fiber_link_friction if fiber_link_friction > 0.0 else 0.0
    p.changeDynamics(body, -1, lateralFriction=mu, spinningFriction=0.0, rollingFriction=0.0, restitution=0.0,
                     physicsClientId=client)
    return body


def set_reel_visible(client: int, body_id: int, reel: ReelConfig, visible: bool) -> None:
    """Draw the reel, or not (alpha 0: TinyRenderer skips it); visual only."""
    rgba = list(reel.rgba) if visible else [0.0, 0.0, 0.0, 0.0]
    p.changeVisualShape(body_id, -1, rgbaColor=rgba, physicsClientId=client)
