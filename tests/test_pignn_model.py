"""The PIGNN's contract: shapes, exact zero on fixed nodes, translation invariance, and a Jacobian that is exact
(control-affine head) — checked against autograd and against finite changes of u; other layouts (3D, two arms)."""

import torch

from coiler.predictor.model import PIGNN, count_parameters


def _model(**kw):
    torch.manual_seed(0)
    args = dict(N=13, d=2, n_u=3, m=2, dt_s=0.1, fixed_nodes=[0], driven_nodes=[12], hidden=16, message_steps=2)
    args.update(kw)
    m = PIGNN(**args).eval()
    m.set_normalisation(0.02, 0.05, torch.full((args["n_u"],), 0.05), 0.02)
    return m


def _history(N=13, d=2, m=2, seed=1):
    g = torch.Generator().manual_seed(seed)
    s = torch.linspace(0, 0.6, N)
    base = torch.zeros(N, d)
    base[:, 0] = s
    base[:, 1] = 0.1 * torch.sin(3 * s)
    return torch.stack([base + 0.002 * k * torch.randn(N, d, generator=g) for k in range(m + 1)])


def test_shapes_fixed_node_and_size():
    m = _model()
    v, J = m.predict_with_jacobian(_history(), torch.tensor([0.05, -0.02, 0.3]))
    assert v.shape == (13, 2) and J.shape == (26, 3)
    assert torch.all(v[0] == 0) and torch.all(J[:2] == 0)
    assert 1_000 < count_parameters(_model(hidden=32, message_steps=3)) < 100_000


def test_jacobian_is_exact():
    m = _model()
    h, u = _history(), torch.tensor([0.05, -0.02, 0.3])
    v, J = m.predict_with_jacobian(h, u)
    auto = torch.autograd.functional.jacobian(lambda uu: m(h, uu).reshape(-1), u)
    torch.testing.assert_close(J, auto, rtol=1e-5, atol=1e-7)
    du = torch.tensor([-0.08, 0.05, -0.5])  # large change: affine in u, so still exact
    torch.testing.assert_close(m(h, u + du).reshape(-1), v.reshape(-1) + J @ du, rtol=1e-5, atol=1e-6)


def test_translation_invariant():
    m = _model()
    h, u = _history(), torch.tensor([0.01, 0.02, -0.1])
    torch.testing.assert_close(m(h, u), m(h + torch.tensor([0.3, -0.7]), u), rtol=1e-5, atol=1e-6)


def test_other_layout_3d_two_arms():
    m = _model(N=7, d=3, n_u=12, fixed_nodes=[], driven_nodes=[0, 6])
    v, J = m.predict_with_jacobian(_history(N=7, d=3), torch.zeros(12))
    assert v.shape == (7, 3) and J.shape == (21, 12)


def test_bad_input_shapes_raise():
    m = _model()
    for h, u in ((torch.zeros(2, 13, 2), torch.zeros(3)), (torch.zeros(3, 12, 2), torch.zeros(3)), (_history(), torch.zeros(2))):
        try:
            m(h, u)
        except ValueError as err:
            assert "must have shape" in str(err)
        else:
            raise AssertionError("expected ValueError")
