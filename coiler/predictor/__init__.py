"""The fiber-dynamics predictor (PIGNN): dataset, model, physics loss, training, evaluation, export.

The loop needs only `load_predictor(path)` (a `coiler.core.interfaces.Predictor` over a TorchScript file)
and `default_model_path(fiber_name)`.
"""

from __future__ import annotations


def load_predictor(path, expect_N=None, expect_d=None, expect_dt_s=None, expect_n_u=None):
    """See `coiler.predictor.export.load_predictor` (imported lazily: torch is heavy)."""
    from coiler.predictor.export import load_predictor as _load

    return _load(path, expect_N=expect_N, expect_d=expect_d, expect_dt_s=expect_dt_s, expect_n_u=expect_n_u)


def default_model_path(fiber_name: str, variant: str = "pignn"):
    """The shipped TorchScript model for ``fiber_name`` (variant 'pignn' or 'no_physics')."""
    from coiler.predictor.export import default_model_path as _default

    return _default(fiber_name, variant)


__all__ = ["load_predictor", "default_model_path"]
