"""The shipped model that uses the rod (structured_deform_dlo1.pt: a `RodStep` + residual) loads and predicts what it
predicted when the rod was made one (issue 23 item 2), through the loader every command uses and through the eager
rebuild from this repository's code (`coiler.predictor.adapt.load_trainable`, the start of `coiler adapt`).

The reference (tests/data/structured_deform_dlo1_reference.json) is written by
``python tests/test_shipped_rod_models.py --record`` (recorded on 2026-12-21 before the rod was unified); re-record it
only for an intended change of the shipped file.
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

from coiler.predictor import load_predictor
from coiler.predictor.adapt import load_trainable
from coiler.predictor.export import MODELS_DIR

MODEL = MODELS_DIR / "structured_deform_dlo1.pt"
REFERENCE = Path(__file__).parent / "data" / "structured_deform_dlo1_reference.json"


def _inputs() -> tuple[torch.Tensor, torch.Tensor]:
    """Three seeded histories (m + 1 = 3 states of the 13 markers, 3D, near a straight hanging cable) and twists."""
    gen = torch.Generator().manual_seed(7)
    base = torch.linspace(0.0, 0.5, 13).view(1, 1, 13, 1) * torch.tensor([1.0, 0.0, 0.0])
    hist = base + 0.01 * torch.randn(3, 3, 13, 3, generator=gen)
    return hist, 0.05 * torch.randn(3, 12, generator=gen)


def _predictions() -> dict:
    hist, u = _inputs()
    pred = load_predictor(MODEL)
    v, J = zip(*(pred.jacobian(hist[b].numpy(), u[b].numpy()) for b in range(len(u))))
    return {"velocity_m_s": np.asarray(v).tolist(), "jacobian": np.asarray(J).tolist()}


def test_the_shipped_structured_model_predicts_its_recorded_reference():
    ref = json.loads(REFERENCE.read_text())
    got = _predictions()
    for key in ("velocity_m_s", "jacobian"):
        np.testing.assert_allclose(np.asarray(got[key]), np.asarray(ref[key]), rtol=1e-6, atol=1e-9, err_msg=key)


def test_the_eager_rebuild_from_this_code_predicts_the_reference():
    ref = json.loads(REFERENCE.read_text())
    model, _ = load_trainable(MODEL)
    hist, u = _inputs()
    with torch.no_grad():
        v, J = model.batched(hist, u)
    np.testing.assert_allclose(v.numpy(), np.asarray(ref["velocity_m_s"]), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(J.numpy(), np.asarray(ref["jacobian"]), rtol=1e-5, atol=1e-7)


if __name__ == "__main__":
    if "--record" in sys.argv:
        REFERENCE.write_text(json.dumps(_predictions()))
        print(f"wrote {REFERENCE}")
