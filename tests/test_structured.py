"""The physics-structured predictor: the rod step against analytic references, θ identification on data from the rod
itself, the exact Jacobian, TorchScript export round-trip, training and the registry's variant check."""

import json

import numpy as np
import pytest
import torch

from coiler.core.errors import DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import DatasetMeta
from coiler.predictor.rod_step import RodStep, bending_matrix, identify, rollout_rod

THETA = dict(bending_m4_s2=0.02, stretch_m2_s2=3e3, damping_1_s=2.0, friction=0.4)


def _rod(N=7, d=2, surface=True, gravity=(), fixed=(0,), driven=None, dt=0.1, **theta):
    driven = [(N - 1, list(range(d)))] if driven is None else driven
    n_u = sum(len(i) for _, i in driven)
    return RodStep(N, d, n_u, dt, [0.08] * (N - 1), list(fixed), driven, list(gravity), surface, **(theta or THETA))


def _straight(N, d, h=0.08):
    x = torch.zeros(N, d, dtype=torch.float64)
    x[:, 0] = torch.arange(N, dtype=torch.float64) * h
    return x


def _settle(rod, x, steps, dt):
    hist = torch.stack([x, x])[None]
    with torch.no_grad():
        for _ in range(steps):
            v, _ = rod(hist, torch.zeros(1, rod.n_u))
            hist = torch.cat([hist[:, 1:], (hist[:, -1] + dt * v.double()).unsqueeze(1)], dim=1)
    return hist[0, -1], v[0]


def test_bending_matrix_vanishes_on_straight_lines_and_is_symmetric_psd():
    rest = np.array([0.02, 0.1, 0.07, 0.1, 0.03])
    Kb = bending_matrix(rest)
    s = np.concatenate([[0.0], np.cumsum(rest)])
    assert np.allclose(Kb, Kb.T) and np.linalg.eigvalsh(Kb).min() > -1e-9
    assert np.allclose(Kb @ np.ones(6), 0.0, atol=1e-9) and np.allclose(Kb @ s, 0.0, atol=1e-6)  # translation, straight
    # a circle of radius R sampled at these arc lengths: energy ½ xᵀKx ≈ ½ L / R² (curvature² · length, interior nodes)
    R = 2.0
    pts = np.c_[R * np.sin(s / R), R * (1 - np.cos(s / R))]
    energy = 0.5 * sum(pts[:, a] @ Kb @ pts[:, a] for a in range(2))
    interior = 0.5 * (rest[:-1] + rest[1:]).sum()
    assert energy == pytest.approx(0.5 * interior / R**2, rel=1e-3)


@pytest.mark.parametrize("d, surface", [(2, True), (3, False)])
def test_a_straight_rod_at_rest_stays_at_rest(d, surface):
    rod = _rod(N=7, d=d, surface=surface)
    x = _straight(7, d)
    with torch.no_grad():
        v, _ = rod(torch.stack([x, x])[None], torch.zeros(1, rod.n_u))
    assert float(v.abs().max()) < 1e-7


@pytest.mark.parametrize("d, alpha", [(2, 1.0), (3, 1.0), (3, 0.5)])
def test_the_driven_marker_moves_exactly_with_its_control(d, alpha):
    rod = RodStep(7, d, d, 0.1, [0.08] * 6, [0], [(6, list(range(d)))], [0.0, 0.0, -9.81] if d == 3 else [], d == 2,
                  implicitness=alpha, **THETA)
    x = _straight(7, d)
    u = torch.tensor([[0.05, -0.03, 0.02][:d]], dtype=torch.float32)
    v, J = rod(torch.stack([x, x])[None], u)
    assert torch.allclose(v[0, -1], u[0], atol=1e-6)
    assert torch.equal(v[0, 0], torch.zeros(d))  # the fixed marker stays
    assert torch.allclose(J[0, -d:], torch.eye(d), atol=1e-6)
    assert float(v[0, 1:-1].detach().abs().max()) > 1e-5  # and the free markers respond to it


@pytest.mark.parametrize("d", [2, 3])
def test_a_clamped_cantilever_under_gravity_matches_euler_bernoulli(d):
    """Tip deflection g·L⁴/(8·k_b) (small deflection, per unit ρA); the clamp is the fixed first segment, whose midpoint
    is the clamp of the discrete second difference (so L is measured from there)."""
    N, L = 31, 0.6
    h = L / (N - 1.5)
    deflection = 0.01 * L
    kb = 9.81 * L**4 / (8.0 * deflection)
    grav = (0.0, -9.81) if d == 2 else (0.0, 0.0, -9.81)
    rod = RodStep(N, d, 0, 1.0, [h] * (N - 1), [0, 1], [], list(grav), False, bending_m4_s2=kb, stretch_m2_s2=1e5, damping_1_s=1.0)
    x = _straight(N, d, h) - torch.tensor([h] + [0.0] * (d - 1), dtype=torch.float64)
    xs, v = _settle(rod, x, 60, 1.0)
    assert float(v.abs().max()) < 1e-9  # at equilibrium
    assert float(-xs[-1, -1]) == pytest.approx(deflection, rel=0.02)


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_jacobian_is_exact_against_finite_differences(alpha):
    rod = RodStep(9, 3, 12, 0.1, [0.08] * 8, [], [(0, [0, 1, 2]), (1, [3, 4, 5]), (7, [6, 7, 8]), (8, [9, 10, 11])],
                  [0.0, 0.0, -9.81], False, implicitness=alpha, **THETA)
    g = torch.Generator().manual_seed(3)
    x = _straight(9, 3) + 0.01 * torch.randn(9, 3, generator=g, dtype=torch.float64)
    hist = torch.stack([x - 0.003 * torch.randn(9, 3, generator=g, dtype=torch.float64), x])[None]
    u = 0.1 * torch.randn(1, 12, generator=g)
    _, J = rod(hist, u)
    eps = 1e-2
    fd = torch.stack([(rod(hist, u + eps * torch.eye(12)[k:k + 1])[0] - rod(hist, u - eps * torch.eye(12)[k:k + 1])[0]).reshape(-1)
                      / (2 * eps) for k in range(12)], dim=1)
    assert torch.allclose(J[0], fd, atol=2e-5 * float(fd.detach().abs().max()) + 1e-6)


def _rod_data(rod, S=8, T=30, seed=0):
    g = torch.Generator().manual_seed(seed)
    N, d = rod.N, rod.d
    x0 = _straight(N, d)
    hist = x0.expand(S, 2, N, d).clone()
    ctrl = (torch.rand(S, T, rod.n_u, generator=g, dtype=torch.float64) - 0.5) * 0.4
    with torch.no_grad():
        full = torch.cat([hist, rollout_rod(rod, hist, ctrl)], dim=1)
    H = 3
    hs = torch.cat([full[:, t - 1:t + 1] for t in range(1, T - H + 1)])
    us = torch.cat([ctrl[:, t - 1:t - 1 + H] for t in range(1, T - H + 1)])
    fs = torch.cat([full[:, t + 1:t + 1 + H] for t in range(1, T - H + 1)])
    return hs, us, fs


@pytest.mark.parametrize("d, surface", [(2, True), (3, False)])
def test_identification_recovers_the_parameters_of_data_from_the_rod_itself(d, surface):
    gravity = (0.0, 0.0, -9.81) if d == 3 else ()
    truth = _rod(d=d, surface=surface, gravity=gravity)
    hs, us, fs = _rod_data(truth)
    rod = _rod(d=d, surface=surface, gravity=gravity, bending_m4_s2=0.06, stretch_m2_s2=1e4, damping_1_s=0.5, friction=0.8)
    losses = identify(rod, hs, us, fs, torch.ones(fs.shape[:3] + (1,), dtype=torch.float64), iterations=40, batch=96)
    got, want = rod.theta_dict(), truth.theta_dict()
    assert min(losses) < 1e-4 * losses[0]
    for key in ("bending_m4_s2", "damping_1_s") + (("friction",) if surface else ()):
        assert got[key] == pytest.approx(want[key], rel=0.05), key


# ------------------------------------------------------------------------------------------ the model as a product
def _meta(d=3, dual=False):
    if dual:  # the two-arm cell: both ends driven by spatial twists (v, ω), gravity along −z
        layout = ({"node": 0, "inputs": list(range(6)), "kind": "spatial_twist"},
                  {"node": 6, "inputs": list(range(6, 12)), "kind": "spatial_twist"})
        return DatasetMeta(N=7, d=3, n_u=12, dt_s=0.1, fixed_nodes=(), control_layout=layout,
                           control_names=tuple(f"u{k}" for k in range(12)), fiber={"name": "fiber_0p6", "length_m": 0.48},
                           gravity_m_s2=(0.0, 0.0, -9.81))
    if d == 3:
        layout = tuple({"node": n, "inputs": list(range(3 * k, 3 * k + 3)), "kind": "marker_velocity"} for k, n in enumerate((0, 1, 5, 6)))
        return DatasetMeta(N=7, d=3, n_u=12, dt_s=0.1, fixed_nodes=(), control_layout=layout,
                           control_names=tuple(f"u{k}" for k in range(12)), fiber={"name": "cable", "length_m": 0.5},
                           rest_lengths_m=(0.02, 0.12, 0.11, 0.12, 0.11, 0.02), gravity_m_s2=(0.0, 0.0, -9.81))
    return DatasetMeta(N=7, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=({"node": 6, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                       control_names=("vx_m_s", "vy_m_s", "wz_rad_s"), fiber={"name": "fiber_0p6", "length_m": 0.48, "friction": 0.3})


def _cfg():
    return PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True}}})


@pytest.mark.parametrize("d, dual", [(2, False), (3, False), (3, True)])
def test_torchscript_export_round_trip_same_outputs_and_exact_jacobian(tmp_path, d, dual):
    from coiler.predictor import load_predictor
    from coiler.predictor.export import export_torchscript, make_metadata
    from coiler.predictor.train import build_model

    torch.manual_seed(0)
    meta = _meta(d, dual)
    model = build_model(meta, _cfg()).eval()
    with torch.no_grad():
        model.gnn.decoder.net[-1].weight.normal_(0.0, 0.5)  # a residual that matters (it starts at zero)
    path = export_torchscript(model, make_metadata(model, meta, _cfg().model_dump(), {}), tmp_path / "structured.pt")
    pred = load_predictor(path, expect_N=7, expect_d=d)
    assert pred.metadata["variant"] == "structured" and set(pred.metadata["rod_theta"]) >= {"bending_m4_s2", "friction"}
    g = np.random.default_rng(1)
    x = np.zeros((7, d))
    x[:, 0] = np.linspace(0, 0.48, 7)
    hist = np.stack([x, x + 0.002 * g.standard_normal((7, d)), x + 0.004 * g.standard_normal((7, d))])
    u = 0.05 * g.standard_normal(meta.n_u)
    with torch.no_grad():
        v_eager, J_eager = model.predict_with_jacobian(torch.tensor(hist, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
    v, J = pred.jacobian(hist, u)
    assert np.allclose(v, v_eager.numpy(), atol=1e-6) and np.allclose(J, J_eager.numpy(), atol=1e-6)
    assert np.allclose(pred.predict(hist, u), v, atol=1e-7)
    eps = 1e-2
    fd = np.stack([(pred.predict(hist, u + eps * e) - pred.predict(hist, u - eps * e)).reshape(-1) / (2 * eps)
                   for e in np.eye(meta.n_u)], axis=1)
    assert np.allclose(J, fd, atol=1e-4 * np.abs(fd).max() + 1e-6)
    if d == 3 and not dual:  # kinematic driven markers: exactly the control
        assert np.allclose(v[[0, 1, 5, 6]], u.reshape(4, 3), atol=1e-6)


def test_variant_check_tells_structured_from_pignn_and_no_physics(tmp_path):
    from coiler.controller_registry import check_model_variant
    from coiler.predictor.manifest import metadata_variant

    md = {"physics_loss": False, "variant": "structured"}
    assert metadata_variant(md) == "structured" and metadata_variant({"physics_loss": True}) == "pignn"
    check_model_variant(tmp_path / "s.pt", md, "structured", "structured")
    for other in ("pignn", "no_physics"):
        with pytest.raises(DataError, match="a structured model"):
            check_model_variant(tmp_path / "s.pt", md, other, other)
    with pytest.raises(DataError, match="a no_physics model"):
        check_model_variant(tmp_path / "n.pt", {"physics_loss": False}, "structured", "structured")


def test_training_fits_theta_first_and_the_checkpoint_reloads(tmp_path):
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.dataset import read_dataset, write_dataset
    from coiler.predictor.synthetic import make_dataset
    from coiler.predictor.train import load_checkpoint, train

    fiber = FiberConfig.model_validate({"name": "f", "length_m": 0.48, "n_markers": 7})
    ds = read_dataset(write_dataset(tmp_path / "d.h5", *make_dataset(fiber, 7, 20, seed=0)))
    cfg = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True, "fit_iterations": 10}},
                                          "training": {"epochs": 1, "physics": {"enabled": False}, "val_horizon": 3}})
    res = train(ds, cfg, tmp_path, progress=False, name="s")
    info = json.loads((tmp_path / "s.log.json").read_text())["structure"]
    assert info["fit"] == "fit_then_joint" and info["theta_fitted"] != info["theta_initial"]
    assert info["fit_rmse_cm_last"] < info["fit_rmse_cm_first"]
    model, meta, c, _ = load_checkpoint(res.checkpoint)
    assert c.model.structure.enabled and model.rod.theta_dict() == pytest.approx(info["theta_final"])
    seg = np.linalg.norm(np.diff(np.stack([t.keypoints_m[0] for t in ds.trajectories.values()]), axis=1), axis=-1)
    assert np.allclose(model.rod.rest.numpy(), np.median(seg, axis=0), rtol=0.1)  # rest lengths from the data


def test_train_defaults_to_structured_on_recordings_only():
    """`coiler train` without --variants: the variant that wins on that kind of data (recordings: structured)."""
    from coiler.commands.train import default_variants

    assert default_variants(_meta(3)) == ["structured"]  # every control a recorded marker's velocity, both ends
    assert default_variants(_meta(2)) == ["pignn"] and default_variants(_meta(3, dual=True)) == ["pignn"]


@pytest.mark.parametrize("d", [2, 3])
def test_clamped_neighbour_turns_with_the_gripper_and_the_jacobian_stays_exact(d):
    """clamp_rotation: a pure rotation of the gripper moves the held marker's neighbour by ω × r (the held marker stays),
    and J is still the exact derivative (finite differences), now with a rotation column."""
    N, n_ang = 7, (1 if d == 2 else 3)
    n_u = d + n_ang
    rod = RodStep(N, d, n_u, 0.1, [0.08] * (N - 1), [0], [(N - 1, list(range(d)))], [0.0, 0.0, -9.81][:d] if d == 3 else [],
                  d == 2, clamped=[(N - 2, N - 1, list(range(d)), list(range(d, n_u)))], **THETA)
    x = _straight(N, d)
    hist = torch.stack([x, x, x])[None]
    omega = torch.zeros(n_u, dtype=torch.float64)
    omega[-1] = 0.5  # ωz
    with torch.no_grad():
        v, J = rod(hist, omega[None])
    r = (x[N - 2] - x[N - 1]).numpy()
    want = np.array([-0.5 * r[1], 0.5 * r[0]]) if d == 2 else np.cross([0.0, 0.0, 0.5], r)
    assert np.allclose(v[0, N - 2].numpy(), want, atol=1e-6) and np.allclose(v[0, N - 1].numpy(), 0.0, atol=1e-7)
    g = torch.Generator().manual_seed(3)
    hist = hist + 0.003 * torch.randn(hist.shape, generator=g, dtype=torch.float64)
    u = 0.05 * torch.randn(1, n_u, generator=g, dtype=torch.float64)
    with torch.no_grad():
        _, J = rod(hist, u)
        eps = 1e-3
        fd = torch.stack([(rod(hist, u + eps * torch.eye(n_u, dtype=torch.float64)[k:k + 1])[0]
                           - rod(hist, u - eps * torch.eye(n_u, dtype=torch.float64)[k:k + 1])[0]).reshape(-1) / (2 * eps)
                          for k in range(n_u)], dim=1)
    assert torch.allclose(J[0].double(), fd.double(), atol=2e-5 * float(fd.abs().max()) + 1e-6)
    assert float(J[0, :, d:].abs().max()) > 0.01  # the rotation now has authority in the rod itself


# ------------------------------------------------------------------------------------ sub-stepping
def _substep_case(d, n):
    """A sub-stepped rod (n fine steps of Δt/n) and an independent fine rod with the same θ, on a bent start moving."""
    from coiler.predictor.structured import SubsteppedRod

    grav = [0.0, 0.0, -9.81] if d == 3 else []
    make = lambda: RodStep(7, d, d, 0.1 / n, [0.08] * 6, [0], [(6, list(range(d)))], grav, d == 2, **THETA)  # noqa: E731
    sub, ref = SubsteppedRod(make(), n), make()
    x = _straight(7, d)
    x[:, 1] = 0.05 * torch.sin(torch.linspace(0, 3, 7, dtype=torch.float64))
    prev = x - 0.1 * 0.2 * torch.linspace(0, 1, 7, dtype=torch.float64).unsqueeze(-1)  # 0.2 m/s at the tip, ramped
    u = torch.tensor([[0.6, -0.4, 0.3][:d]], dtype=torch.float64)  # a fast drive: 0.6 m/s
    return sub, ref, torch.stack([prev, x])[None], u


@pytest.mark.parametrize("d, n", [(2, 10), (3, 10), (3, 4)])
def test_substepped_rod_equals_n_single_steps_of_dt_over_n(d, n):
    """One model step of Δt = n steps of the fine rod (Δt/n), started from the model step's velocity, control held;
    the same in training mode; the driven marker moves exactly u·Δt; J = the composite step's derivative (central
    differences)."""
    sub, ref, hist, u = _substep_case(d, n)
    x, h = hist[0, -1], 0.1 / n
    fine = torch.stack([x - h * (hist[0, -1] - hist[0, -2]) / 0.1, x])[None]
    with torch.no_grad():
        for _ in range(n):
            v, _ = ref(fine, u)
            fine = torch.stack([fine[:, 1], fine[:, 1] + h * v.double()], dim=1)
        want = (fine[0, 1] - x) / 0.1
        sub.eval()
        v_eval, J = sub(hist, u)
        sub.train()
        v_train, _ = sub(hist, u)
    assert sub.dt_s == pytest.approx(0.1)
    assert torch.allclose(v_eval[0].double(), want, atol=1e-6) and torch.allclose(v_train[0].double(), want, atol=1e-6)
    assert torch.allclose(v_eval[0, -1].double(), u[0], atol=1e-6) and float(v_eval[0, 0].abs().max()) == 0.0
    sub.eval()
    eps = 1e-3
    with torch.no_grad():
        fd = torch.stack([(sub(hist, u + eps * e)[0] - sub(hist, u - eps * e)[0]).reshape(-1) / (2 * eps)
                          for e in torch.eye(d, dtype=torch.float64)], dim=1)
    assert torch.allclose(J[0], fd, atol=2e-3 * float(fd.abs().max()))
    assert torch.allclose(J[0, -d:], torch.eye(d), atol=1e-4)


def test_one_substep_is_the_rod_itself_and_substeps_follow_the_rate():
    from coiler.predictor.structured import SubsteppedRod
    from coiler.predictor.structured_fit import substeps

    sub, ref, hist, u = _substep_case(3, 1)
    one = SubsteppedRod(ref, 1).eval()
    with torch.no_grad():
        assert torch.allclose(one(hist, u)[0], ref(hist, u)[0], atol=1e-7)
    cfg = lambda hz: PredictorConfig.model_validate({"model": {"structure": {"enabled": True, "rod_rate_hz": hz}}})  # noqa: E731
    m10, m100 = _meta(3), _meta(3).__class__(**{**_meta(3).__dict__, "dt_s": 0.01})
    assert (substeps(m10, cfg(100.0)), substeps(m100, cfg(100.0)), substeps(m10, cfg(0.0)), substeps(m10, cfg(50.0))) == (10, 1, 1, 5)


def test_substepped_structured_model_trains_exports_and_keeps_its_jacobian(tmp_path):
    """rod_rate_hz 100 at a 10 Hz layout: the rod inside is sub-stepped (10), θ shared with the fine rod, the
    checkpoint state reloads into a fresh model, and the TorchScript file predicts the same with J = finite differences."""
    from coiler.predictor import load_predictor
    from coiler.predictor.export import export_torchscript, make_metadata
    from coiler.predictor.structured import SubsteppedRod
    from coiler.predictor.train import build_model, build_model_for_state

    cfg = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True, "rod_rate_hz": 100.0}}})
    meta = _meta(3)
    torch.manual_seed(0)
    model = build_model(meta, cfg).eval()
    assert isinstance(model.rod, SubsteppedRod) and model.rod.substeps == 10
    assert model.rod.log_theta is model.rod.fine.log_theta and len(list(model.parameters())) == len({id(p) for p in model.parameters()})
    with torch.no_grad():
        model.rod.log_theta.add_(0.3)
        model.gnn.decoder.net[-1].weight.normal_(0.0, 0.5)
    again = build_model_for_state(meta, cfg, model.state_dict())
    again.load_state_dict(model.state_dict())
    assert again.rod.fine.theta_dict() == pytest.approx(model.rod.theta_dict())
    path = export_torchscript(model, make_metadata(model, meta, cfg.model_dump(), {}), tmp_path / "sub.pt")
    pred = load_predictor(path, expect_N=7, expect_d=3)
    assert pred.metadata["rod_substeps"] == 10
    g = np.random.default_rng(2)
    x = np.zeros((7, 3))
    x[:, 0] = np.cumsum([0.0, *meta.rest_lengths_m])
    hist = np.stack([x, x + 0.0005 * g.standard_normal((7, 3)), x + 0.001 * g.standard_normal((7, 3))])
    ends = 0.3 * g.standard_normal((2, 3))
    u = np.concatenate([ends[0], ends[0], ends[1], ends[1]])  # each held end moves as one (its two markers together)
    v, J = pred.jacobian(hist, u)
    with torch.no_grad():
        v_eager = again.eval()(torch.tensor(hist, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
    assert np.allclose(v, v_eager.numpy(), atol=1e-5)
    from coiler.predictor.evaluate import velocities
    hb, ub = torch.tensor(hist, dtype=torch.float32)[None], torch.tensor(u, dtype=torch.float32)[None]
    with torch.no_grad():
        assert torch.allclose(velocities(again, hb, ub), again.batched(hb, ub)[0], atol=1e-6)  # rollouts skip J, same v
    eps = 1e-2
    fd = np.stack([(pred.predict(hist, u + eps * e) - pred.predict(hist, u - eps * e)).reshape(-1) / (2 * eps)
                   for e in np.eye(12)], axis=1)
    assert np.allclose(J, fd, atol=1e-2 * np.abs(fd).max())  # float32 sub-step outputs limit the differences' precision


def test_shipped_structured_model_predicts_the_same_with_substepping_off():
    """The shipped DEFORM DLO1 structured file rebuilt by today's code (its config has no rod_rate_hz: one rod step)
    gives the file's own outputs and Jacobian."""
    from coiler.predictor import load_predictor
    from coiler.predictor.adapt import load_trainable
    from coiler.predictor.export import MODELS_DIR
    from coiler.predictor.structured import SubsteppedRod

    path = MODELS_DIR / "structured_deform_dlo1.pt"
    model, md = load_trainable(path)
    assert not isinstance(model.rod, SubsteppedRod) and md.get("config", {}).get("model", {}).get("structure", {}).get("rod_rate_hz", 0.0) == 0.0
    pred = load_predictor(path)
    g = np.random.default_rng(3)
    x = np.zeros((13, 3))
    x[:, 0] = np.cumsum([0.0, *md["rest_lengths_m"]])
    hist = np.stack([x + 0.003 * k * g.standard_normal((13, 3)) for k in range(model.m + 1)])
    u = 0.2 * g.standard_normal(12)
    v, J = pred.jacobian(hist, u)
    with torch.no_grad():
        v_e, J_e = model.predict_with_jacobian(torch.tensor(hist, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
    assert np.allclose(v, v_e.numpy(), atol=1e-6) and np.allclose(J, J_e.numpy(), atol=1e-6)
