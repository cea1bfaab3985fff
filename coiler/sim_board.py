"""A textured ChArUco calibration board lying on the simulated table (visual only: no collision, no mass).

It joins perception's board definition and the PyBullet rig, so it lives on the application floor, above both.

The board is one textured quad (two triangles with explicit texture coordinates), so the printed pattern
maps onto the table exactly as `perception.calibration.board_to_table` says, with a white margin of half a
square around it (ArUco needs a quiet zone). The texture PNG is written to a temporary folder that lives as
long as the returned handle.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from perception.calibration import board_image, board_to_table
from perception.config import BoardConfig, BoardPlacement


@dataclass
class PlacedBoard:
    """A board in a pybullet client: body_id, texture_id; `remove()` takes it out again."""

    client: int
    body_id: int
    texture_id: int
    _tmp: tempfile.TemporaryDirectory = field(repr=False)

    def remove(self) -> None:
        p.removeBody(self.body_id, physicsClientId=self.client)
        self._tmp.cleanup()


def place_board(client: int, cfg: BoardConfig, placement: BoardPlacement, grid: int = 1) -> PlacedBoard:
    """Add the board `cfg` to pybullet client `client`, face up at `placement` (printed surface at z = origin_m[2]).

    grid: the quad is split into grid × grid cells (two triangles each). TinyRenderer maps textures affinely per
    triangle, which bends the printed lines of a board seen at a slant; small cells keep that error negligible
    (1 = one quad, enough for a board lying flat under a near-nadir camera).
    """
    ppsq = cfg.texture_px_per_square
    margin_px = ppsq // 2
    img = board_image(cfg)
    img = cv2.copyMakeBorder(img, margin_px, margin_px, margin_px, margin_px, cv2.BORDER_CONSTANT, value=255)
    tmp = tempfile.TemporaryDirectory(prefix="coiler_board_")
    png = Path(tmp.name) / "charuco.png"
    cv2.imwrite(str(png), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    margin_m = margin_px * cfg.square_length_m / ppsq
    w = cfg.squares_x * cfg.square_length_m
    h = cfg.squares_y * cfg.square_length_m
    r_tb, t_tb = board_to_table(placement)
    if grid == 1:
        # quad corners in the board frame (x along the board, y across), margin included; texture (u, v) per corner
        xb = np.array([[-margin_m, -margin_m], [w + margin_m, -margin_m], [w + margin_m, h + margin_m], [-margin_m, h + margin_m]])
        uv = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
        indices = [0, 2, 1, 0, 3, 2, 0, 1, 2, 0, 2, 3]
    else:
        fu, fv = np.meshgrid(np.linspace(0.0, 1.0, grid + 1), np.linspace(0.0, 1.0, grid + 1), indexing="xy")
        fu, fv = fu.ravel(), fv.ravel()
        xb = np.column_stack([-margin_m + fu * (w + 2 * margin_m), -margin_m + fv * (h + 2 * margin_m)])
        uv = np.column_stack([fu, 1.0 - fv])
        indices = []
        for j in range(grid):
            for i in range(grid):
                a, b = j * (grid + 1) + i, j * (grid + 1) + i + 1
                c, d = a + grid + 1, b + grid + 1
                indices += [a, d, b, a, c, d, a, b, d, a, d, c]  # both windings: seen from either side
    verts = np.column_stack([xb, np.zeros(len(xb))]) @ r_tb.T + t_tb
    normal = (r_tb @ np.array([0.0, 0.0, -1.0])).tolist()
    visual = p.createVisualShape(
        p.GEOM_MESH,
        vertices=verts.tolist(),
        indices=indices,
        uvs=uv.tolist(),
        normals=[normal] * len(verts),
        physicsClientId=client,
    )
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=visual, physicsClientId=client)
    tex = p.loadTexture(str(png), physicsClientId=client)
    p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return PlacedBoard(client, body, tex, tmp)


def capture_board_images(rig, calibration) -> list[np.ndarray]:
    """One RGB image (H, W, 3) uint8 per board placement of `calibration` (a `CalibrationConfig`), from a reset `SimRig`.

    The board is put into the rig's pybullet client (``rig.client``), the rig's camera renders (``rig.capture()``),
    and the board is taken out again, so the rig is left as it was (the board is visual only: no physics changes).
    """
    images = []
    for placement in calibration.placements:
        board = place_board(rig.client, calibration.board, placement)
        try:
            images.append(rig.capture().rgb.copy())
        finally:
            board.remove()
    return images
