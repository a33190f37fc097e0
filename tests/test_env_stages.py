"""FoldEnv's stages one by one (fold_warp/env/*) against NumPy / analytic references on small inputs."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from fold_warp.env.actions import clamp_actions, reference_actions, write_targets
from fold_warp.env.assistance import draw_gains, feed_forward, prescribe_object
from fold_warp.env.config import EnvConfig
from fold_warp.env.observations import observations
from fold_warp.env.draws import WorldDraws
from fold_warp.env.resets import reset_state, start_frames
from fold_warp.env.reward_terms import reward_terms
from fold_warp.env.state import anchor_world, hand_state, object_state
from fold_warp.env.tables import contact_slots, reference_gacc
from fold_warp.env.terminations import Terminations
from fold_warp.errors import SimulationError
from fold_warp.sim import rewards as R

RNG = np.random.default_rng(11)
f32 = lambda x: torch.tensor(np.asarray(x), dtype=torch.float32)  # noqa: E731


def _quats(n, seed=0):
    return Rotation.random(n, random_state=seed).as_quat()[:, [3, 0, 1, 2]]  # w, x, y, z


def _rot(q_wxyz):
    q = np.asarray(q_wxyz, np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]].reshape(-1, 4))


def _hands(nu=20):
    """Two hands on a ctrl vector of `nu`: left wrist 0-5 + fingers 6, 7; right wrist 10-15 + 16-18."""
    return SimpleNamespace(wrist_act=[torch.arange(0, 6), torch.arange(10, 16)],
                           finger_act=[torch.tensor([6, 7]), torch.tensor([16, 17, 18])],
                           finger_lo=[f32([-1.0, 0.0]), f32([0.0, -0.5, 0.1])],
                           finger_hi=[f32([1.0, 2.0]), f32([1.5, 0.5, 0.3])], n_act=[8, 9],
                           home_wrist=f32(np.arange(12) * 0.1))


# ------------------------------------------------------------------ tables
def test_contact_slots_map_every_hand_geom_to_its_nearest_named_ancestor():
    import mujoco

    xml = """<mujoco><worldbody>
      <body name="lpalm"><geom size=".01"/><body name="l1"><geom size=".01"/><body name="l2"><geom size=".01"/></body></body></body>
      <body name="rpalm"><geom size=".01"/><body name="r1"><geom size=".01"/></body></body>
      <body name="bottom"><geom size=".01"/><geom size=".02"/><body name="top"><geom size=".01"/></body></body>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    body = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    geoms_of = lambda *names: [g for g in range(m.ngeom) if m.geom_bodyid[g] in [body(n) for n in names]]  # noqa: E731
    hands = {"left": SimpleNamespace(geoms=geoms_of("lpalm", "l1", "l2")),
             "right": SimpleNamespace(geoms=geoms_of("rpalm", "r1"))}
    # l1 is not a named link: its geom belongs to lpalm; right hand has r1 only: rpalm's geom has none
    out = contact_slots(m, hands, {"left": ["lpalm", "l2"], "right": ["r1"]}, {"top": body("top"), "bottom": body("bottom")})
    slot = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]): int(out["geom_slot"][g])
            for g in hands["left"].geoms + hands["right"].geoms}
    assert slot == {"lpalm": 0, "l1": 0, "l2": 1, "rpalm": -1, "r1": 2}
    assert out["slot_side"].tolist() == [0, 0, 1] and out["n_slots"] == 3
    side = [int(out["geom_side"][g]) for g in range(m.ngeom)]
    assert side == [0, 0, 0, 1, 1, -1, -1, -1]
    assert [int(p) for p in out["geom_part"]] == [-1] * 5 + [1, 1, 0]


def test_reference_gacc_is_the_velocity_difference_over_the_step():
    T, dt = 6, 1.0 / 60.0
    q, v, w, av = _quats(T), RNG.normal(size=(T, 3)), RNG.normal(size=(T, 3)), RNG.normal(size=T)
    got = reference_gacc(f32(q), f32(v), f32(w), f32(av), dt).numpy()
    wb = _rot(q).inv().apply(w)  # body-frame angular velocity
    vel = np.concatenate([v, wb, av[:, None]], 1)
    want = np.zeros_like(vel)
    want[1:] = (vel[1:] - vel[:-1]) / dt
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-2)
    assert (got[0] == 0).all()


# ------------------------------------------------------------------ actions
def test_write_targets_absolute_residual_and_hands_away():
    W, nu = 3, 20
    tb = _hands(nu)
    a = f32(RNG.uniform(-1, 1, (W, 17)))
    wrist_next = f32(RNG.normal(size=(W, 2, 6)))
    ctrl_next = f32(RNG.uniform(-0.5, 1.5, (W, nu)))
    scale = np.array([0.1] * 3 + [1.0] * 3)
    an = a.numpy()
    for mode in ("absolute", "residual", "away"):
        ctrl = torch.zeros(W, nu)
        write_targets(ctrl, a, wrist_next, tb, (0.1, 1.0), hands_away=mode == "away",
                      ctrl_next=ctrl_next if mode == "residual" else None, finger_scale=0.2)
        c = ctrl.numpy()
        o = 0
        for s in range(2):
            aw, af = an[:, o:o + 6], an[:, o + 6:o + tb.n_act[s]]
            o += tb.n_act[s]
            lo, hi, fa = tb.finger_lo[s].numpy(), tb.finger_hi[s].numpy(), tb.finger_act[s].numpy()
            if mode == "away":
                want_w, want_f = np.broadcast_to(tb.home_wrist.numpy()[6 * s:6 * s + 6], (W, 6)), np.broadcast_to(lo, af.shape)
            elif mode == "absolute":
                want_w, want_f = wrist_next.numpy()[:, s] + scale * aw, lo + (af + 1) / 2 * (hi - lo)
            else:
                want_w, want_f = wrist_next.numpy()[:, s] + scale * aw, np.clip(ctrl_next.numpy()[:, fa] + 0.2 * af, lo, hi)
            np.testing.assert_allclose(c[:, tb.wrist_act[s].numpy()], want_w, atol=1e-6)
            np.testing.assert_allclose(c[:, fa], want_f, atol=1e-6)
        assert (c[:, [8, 9, 19]] == 0).all()  # actuators of neither hand stay untouched


def test_reference_actions_command_the_reference_exactly():
    W, nu = 4, 20
    tb = _hands(nu)
    lo, hi = torch.cat(tb.finger_lo), torch.cat(tb.finger_hi)
    ctrl_next = torch.zeros(W, nu)
    ctrl_next[:, torch.cat(tb.finger_act)] = lo + f32(RNG.uniform(0, 1, (W, 5))) * (hi - lo)
    wrist_next = f32(RNG.normal(size=(W, 2, 6)))
    for residual in (False, True):
        a = reference_actions(ctrl_next, tb, residual)
        assert a.shape == (W, 17) and (a[:, [0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13]] == 0).all()
        ctrl = torch.zeros(W, nu)
        write_targets(ctrl, a, wrist_next, tb, (0.1, 1.0), ctrl_next=ctrl_next if residual else None)
        fa = torch.cat(tb.finger_act)
        np.testing.assert_allclose(ctrl[:, fa].numpy(), ctrl_next[:, fa].numpy(), atol=1e-6)
        np.testing.assert_allclose(ctrl[:, tb.wrist_act[1]].numpy(), wrist_next[:, 1].numpy(), atol=1e-7)
    assert (reference_actions(ctrl_next, tb, True)[:, [6, 7, 14, 15, 16]] == 0).all()


def test_clamp_actions_clips_and_checks_the_shape():
    a = clamp_actions(np.array([[2.0, -3.0, 0.5]]), 1, 3, "cpu")
    assert a.dtype == torch.float32 and a.tolist() == [[1.0, -1.0, 0.5]]
    with pytest.raises(SimulationError, match=r"expected \(2, 3\)"):
        clamp_actions(np.zeros((1, 3)), 2, 3, "cpu")


# ------------------------------------------------------------------ assistance
def _object_tables(T=5):
    q = _quats(T, 3)
    q[2] = -q[2]  # a sign flip between steps 1 and 2: the blend takes the shorter arc
    return SimpleNamespace(r_pos=f32(RNG.normal(size=(T, 3))), r_quat=f32(q), r_alpha=f32(RNG.uniform(0, 1, T)),
                           r_linvel=f32(RNG.normal(size=(T, 3))), r_angvel=f32(RNG.normal(size=(T, 3))),
                           r_alpha_vel=f32(RNG.normal(size=T)), obj_q=slice(2, 9), obj_v=slice(1, 7), hinge_q=9, hinge_v=7)


def test_prescribe_object_blends_the_reference_between_steps():
    tb = _object_tables()
    t0, t1, u = torch.tensor([0, 1, 3]), torch.tensor([1, 2, 4]), 0.25
    q, v = torch.zeros(3, 11), torch.zeros(3, 9)
    prescribe_object(q, v, tb, t0, t1, u)
    P, Q = tb.r_pos.numpy(), tb.r_quat.numpy().astype(np.float64)
    for i, (a, b) in enumerate(zip(t0.tolist(), t1.tolist())):
        qb = Q[b] if Q[a] @ Q[b] >= 0 else -Q[b]
        quat = (1 - u) * Q[a] + u * qb
        quat /= np.linalg.norm(quat)
        np.testing.assert_allclose(q[i, 2:5].numpy(), (1 - u) * P[a] + u * P[b], atol=1e-6)
        np.testing.assert_allclose(q[i, 5:9].numpy(), quat, atol=1e-6)
        np.testing.assert_allclose(q[i, 9].item(), (1 - u) * tb.r_alpha[a].item() + u * tb.r_alpha[b].item(), atol=1e-6)
        np.testing.assert_allclose(v[i, 1:4].numpy(), tb.r_linvel[a].numpy(), atol=1e-7)
        np.testing.assert_allclose(v[i, 4:7].numpy(), _rot(quat).inv().apply(tb.r_angvel[a].numpy())[0], atol=1e-5)
        np.testing.assert_allclose(v[i, 7].item(), tb.r_alpha_vel[a].item(), atol=1e-7)
    assert (q[:, [0, 1, 10]] == 0).all() and (v[:, [0, 8]] == 0).all()


def test_feed_forward_weight_damping_and_velocity_forces_scaled_by_the_level():
    W, T = 3, 4
    g = f32(RNG.normal(size=(W, 7)))
    vf = f32(RNG.normal(size=(W, 7)))
    tb = SimpleNamespace(obj_mass_table=SimpleNamespace(gravity=lambda quat, alpha, grav, lookup=None: g.clone() * grav / 9.81,
                                                        velocity_forces=lambda quat, alpha, w, lookup=None: vf * w[:, :1]),
                         hinge_damping=0.3, r_alpha_vel=f32(RNG.normal(size=T)))
    tn, level = torch.tensor([1, 3, 0]), f32([1.0, 0.5, 0.0])
    w = f32(RNG.normal(size=(W, 3)))
    got = feed_forward(tb, None, None, tn, level, 9.81, w).numpy()
    want = g.numpy() + vf.numpy() * w.numpy()[:, :1]
    want[:, 6] += 0.3 * tb.r_alpha_vel.numpy()[tn.numpy()]
    np.testing.assert_allclose(got, want * level.numpy()[:, None], rtol=1e-5, atol=1e-5)
    assert (got[2] == 0).all()  # zero assistance: exactly zero
    no_w = feed_forward(tb, None, None, tn, level, 9.81).numpy()
    np.testing.assert_allclose(no_w[:, :6], g.numpy()[:, :6] * level.numpy()[:, None], atol=1e-6)


def test_draw_gains_span_the_curriculum_bounds():
    gains = {"kp": (40.0, 80.0), "kv": (2.0, 5.0), "force_range": 50.0}
    kp, kv, fr = draw_gains(gains, f32([0.0, 0.5, 1.0]))
    assert kp.tolist() == [40.0, 60.0, 80.0] and kv.tolist() == [2.0, 3.5, 5.0] and fr == 50.0


def test_voc_with_zero_gains_applies_nothing(make_env):
    env = make_env(mode="baseline", field=False, nworld=2)
    env.kp_gain.zero_()
    env.kv_gain.zero_()
    env.step(env.reference_action())
    assert (env.views["qfrc_applied"][:, env.voc_dofs] == 0).all()


@pytest.mark.parametrize("substeps", [1, 2, 6])
def test_voc_on_the_reference_gives_the_reference_acceleration(make_env, substeps):
    """The clip's velocities are forward differences (step t's moves the object from t to t+1): an
    object at step t's pose moving with step t - 1's velocity, steered towards t + 1, is on the
    reference. The VOC then gives the object's own forces (feed_forward) plus M times the reference's
    acceleration over the step, exactly for one substep; over n semi-implicit substeps a little
    more, M (M + c I)^-1 (M + c1 I) acc with c = (kp s dt + kv) dt, c1 = (kp dt + kv) dt,
    s = (n + 1) / 2n: the pose the integrator's earlier velocity update leaves short. It used step
    t + 1's velocity (the object ran a step ahead where the motion changes at once: the real
    ketchup's cap, 19.7 deg off), then took the pose error from where the object is rather than
    where it coasts to (a step ahead at any constant speed: the ketchup's 10.9 deg, now 1.6)."""
    from fold_warp.env.assistance import voc_force
    from fold_warp.env.state import ObjectState
    from fold_warp.sim import rewards as R
    from fold_warp.sim.voc import semi_implicit_share

    env = make_env(mode="baseline", field=False, nworld=3)
    env.voc_substeps = substeps
    change = (env.r_linvel[1:] - env.r_linvel[:-1]).norm(dim=-1) + (env.r_alpha_vel[1:] - env.r_alpha_vel[:-1]).abs()
    t = torch.cat([torch.topk(change[1:], 2).indices + 2, torch.tensor([1])])  # where the velocity changes most
    tn, tv, tp = t + 1, t, t - 1
    assert change[t[:2] - 1].min() > 1e-3  # the two velocities differ: the test can tell them apart
    quat = env.r_quat[t]
    obj = ObjectState(env.r_pos[t].clone(), quat.clone(), env.r_linvel[tp].clone(),
                      R.quat_apply_inv(quat, env.r_angvel[tp]), env.r_alpha[t].clone(), env.r_alpha_vel[tp].clone())
    kp, kv = torch.full((3,), 80.0), torch.full((3,), 5.0)
    g = float(-env.scene.model.opt.gravity[2])
    got = voc_force(env, obj, tn, kp, kv, torch.full((3,), 1e4), 80.0, g).double()
    M = env.obj_mass_table.mass_matrix(quat, obj.alpha).double()
    ff = feed_forward(env, quat, obj.alpha, tv, kp / 80.0, g, obj.angvel_b).double()
    dt = env.voc_dt
    acc = env.r_gacc[tv].double()  # (v[t] - v[t-1]) / dt (reference_gacc)
    eye = torch.eye(7, dtype=torch.float64)
    c = (80.0 * semi_implicit_share(substeps) * dt + 5.0) * dt
    c1 = (80.0 * dt + 5.0) * dt
    want = (M @ torch.linalg.solve(M + c * eye, ((M + c1 * eye) @ acc.unsqueeze(-1)))).squeeze(-1) + ff
    torch.testing.assert_close(got, want, rtol=2e-3, atol=2e-3 * float(want.abs().max()))
    if substeps == 1:
        torch.testing.assert_close(got, (M @ acc.unsqueeze(-1)).squeeze(-1) + ff, rtol=2e-3,
                                   atol=2e-3 * float(want.abs().max()))


# ------------------------------------------------------------------ state
def test_state_readers_slice_normalise_and_rotate():
    W = 3
    qpos, qvel = f32(RNG.normal(size=(W, 11))), f32(RNG.normal(size=(W, 9)))
    s = object_state(qpos, qvel, slice(2, 9), slice(1, 7), 9, 7)
    q = qpos.numpy()[:, 5:9]
    np.testing.assert_allclose(s.quat.numpy(), q / np.linalg.norm(q, axis=1, keepdims=True), atol=1e-6)
    assert torch.equal(s.pos, qpos[:, 2:5]) and torch.equal(s.linvel, qvel[:, 1:4])
    assert torch.equal(s.angvel_b, qvel[:, 4:7]) and torch.equal(s.alpha, qpos[:, 9]) and torch.equal(s.alpha_vel, qvel[:, 7])
    site, xpos, xquat = f32(RNG.normal(size=(W, 12, 3))), f32(RNG.normal(size=(W, 5, 3))), f32(RNG.normal(size=(W, 5, 4)))
    h = hand_state(site, xpos, xquat, torch.tensor([[0, 1], [2, 3]]), torch.tensor([[4], [5]]), torch.tensor([1, 3]))
    assert h.kp.shape == (W, 2, 2, 3) and torch.equal(h.tips[:, 1, 0], site[:, 5]) and torch.equal(h.wpos, xpos[:, [1, 3]])
    np.testing.assert_allclose(h.wquat.norm(dim=-1).numpy(), 1.0, atol=1e-6)
    local = f32(RNG.normal(size=(4, 3)))
    body = torch.tensor([0, 2, 2, 4])
    got = anchor_world(xpos, xquat, body, local).numpy()
    for w in range(W):
        for n, b in enumerate(body.tolist()):
            want = xpos[w, b].numpy() + _rot(xquat[w, b].numpy()).apply(local[n].numpy())[0]
            np.testing.assert_allclose(got[w, n], want, atol=1e-5)


# ------------------------------------------------------------------ observations
def test_observations_against_numpy():
    W, T, nq, nv, F, N = 3, 6, 14, 12, 2, 5
    tb = SimpleNamespace(T=T, r_quat=f32(_quats(T, 4)), r_wrist_quat=f32(_quats(2 * T, 5).reshape(T, 2, 4)),
                         r_pos=f32(RNG.normal(size=(T, 3))), r_alpha=f32(RNG.normal(size=T)),
                         r_wrist_pos=f32(RNG.normal(size=(T, 2, 3))), r_finger_ctrl=f32(RNG.normal(size=(T, 3))),
                         finger_qpos=torch.tensor([9, 10, 11, 12]), finger_qvel=torch.tensor([8, 9, 10, 11]),
                         finger_act_qpos=torch.tensor([9, 11, 12]))
    t = torch.tensor([0, 4, 5], dtype=torch.int32)
    qpos, qvel = f32(RNG.normal(size=(W, nq))), f32(RNG.normal(size=(W, nv)))
    obj = object_state(qpos, qvel, slice(0, 7), slice(0, 6), 7, 6)
    hq = f32(_quats(2 * W, 6).reshape(W, 2, 4))
    hands = SimpleNamespace(tips=f32(RNG.normal(size=(W, 2, F, 3))), wpos=f32(RNG.normal(size=(W, 2, 3))), wquat=hq)
    anchors = f32(RNG.normal(size=(W, N, 3)))
    latent = f32(RNG.normal(size=(W, 4)))
    got = observations(tb, t, qpos, qvel, obj, hands, anchors, latent).numpy()
    n = lambda x: x.numpy().astype(np.float64)  # noqa: E731
    for w in range(W):
        tt = min(int(t[w]), T - 1)
        tn = min(tt + 1, T - 1)
        rv = (_rot(n(tb.r_quat[tn])) * _rot(n(obj.quat[w])).inv()).as_rotvec()[0]
        wrv = (_rot(n(tb.r_wrist_quat[tn])) * _rot(n(hq[w])).inv()).as_rotvec().ravel()
        d = np.linalg.norm(n(hands.tips[w]).reshape(-1, 1, 3) - n(anchors[w])[None], axis=-1).min(-1)
        want = np.concatenate([n(qpos[w, 9:13]), n(qvel[w, 8:12]), n(hands.wpos[w]).ravel(), n(hq[w]).ravel(),
                               n(obj.pos[w]), n(obj.quat[w]), n(obj.linvel[w]), n(obj.angvel_b[w]), [n(obj.alpha)[w]],
                               [n(obj.alpha_vel)[w]], n(tb.r_pos[tn]) - n(obj.pos[w]), rv,
                               [n(tb.r_alpha)[tn] - n(obj.alpha)[w]], (n(tb.r_wrist_pos[tn]) - n(hands.wpos[w])).ravel(),
                               wrv, n(tb.r_finger_ctrl[tn]) - n(qpos[w, [9, 11, 12]]), d, [tt / (T - 1)], n(latent[w])])
        np.testing.assert_allclose(got[w], want, atol=2e-5)
    assert observations(tb, t, qpos, qvel, obj, hands, anchors).shape == (W, got.shape[1] - 4)
    # a view (the imitator's: the same hands, another object and anchors) after the latent, the hand
    # parts computed once: equal to the native observation of that object on its own
    obj2 = object_state(qpos + 0.1, qvel - 0.2, slice(0, 7), slice(0, 6), 7, 6)
    anchors2 = anchors + 0.05
    both = observations(tb, t, qpos, qvel, obj, hands, anchors, latent, views=((obj2, anchors2),))
    alone = observations(tb, t, qpos, qvel, obj2, hands, anchors2)
    assert torch.equal(both, torch.cat([torch.as_tensor(got), alone], 1))


# ------------------------------------------------------------------ terminations
def test_terminations_clip_end_failure_nan_and_overflow():
    cfg = EnvConfig()
    term = Terminations(cfg, imitator=False)
    t = torch.tensor([99, 10, 10, 10, 10])
    info = {"pos_err": f32([0.0, 0.2, 0.0, 0.0, 0.0]), "rot_err_deg": f32([0.0, 0.0, 45.0, 0.0, 0.0])}
    bad = torch.tensor([False, False, False, True, False])
    ovf = torch.tensor([0, 0, 0, 0, 2])
    done, info = term(t, 100, info, bad, ovf)
    assert done.tolist() == [True, True, True, True, True]
    assert info["timeout"].tolist() == [True, False, False, False, False]
    assert info["time_out"].tolist() == [True, False, False, False, False]
    assert info["failed"].tolist() == [False, True, True, False, False]
    assert info["overflow"].tolist() == [False] * 4 + [True]
    assert info["nan"].tolist() == [False, False, False, True, True]
    # the counter did not grow: no overflow this step; no early termination in the imitator
    done, info = term(torch.full((5,), 10), 100, {"pos_err": torch.zeros(5), "rot_err_deg": torch.zeros(5)},
                      torch.zeros(5, dtype=torch.bool), ovf)
    assert not done.any() and not info["overflow"].any()
    imit = Terminations(cfg, imitator=True)
    done, info = imit(torch.full((2,), 5), 100, {"pos_err": f32([1.0, 1.0]), "rot_err_deg": f32([90.0, 0.0])},
                      torch.zeros(2, dtype=torch.bool), torch.tensor([0, 3]))
    assert done.tolist() == [False, True] and not info["failed"].any()
    keep = Terminations(EnvConfig(terminate_on_overflow=False), imitator=False)
    done, info = keep(torch.full((1,), 5), 100, {"pos_err": f32([0.0]), "rot_err_deg": f32([0.0])},
                      torch.zeros(1, dtype=torch.bool), torch.tensor([1]))
    assert not done.any() and info["overflow"].all()


# ------------------------------------------------------------------ resets
def test_start_frames_first_or_random_within_the_clip():
    draws = WorldDraws(seed=3, nworld=4000, device="cpu")
    t0 = start_frames(EnvConfig(), 100, draws)
    assert t0.tolist() == [0] * 4000 and t0.dtype == torch.int32 and int(draws.counter) == 0  # no draw
    t0 = start_frames(EnvConfig(random_start=True, min_episode=97), 100, draws)
    assert int(draws.counter) == 1 and set(t0.tolist()) == {0, 1, 2}  # [0, T - min_episode)
    assert start_frames(EnvConfig(random_start=True, min_episode=200), 100, draws).tolist() == [0] * 4000  # hi >= 1


def test_reset_state_is_the_reference_at_the_start_frame():
    T, nq, nv = 5, 11, 9
    tb = _object_tables(T)
    tb.r_qpos, tb.r_ctrl = f32(RNG.normal(size=(T, nq))), f32(RNG.normal(size=(T, 4)))
    t0 = torch.tensor([0, 3], dtype=torch.int32)
    before = tb.r_qpos.clone()
    q, qv, ctrl = reset_state(tb, t0, nv)
    np.testing.assert_array_equal(q.numpy(), tb.r_qpos.numpy()[[0, 3]])
    np.testing.assert_array_equal(ctrl.numpy(), tb.r_ctrl.numpy()[[0, 3]])
    for i, k in enumerate([0, 3]):
        np.testing.assert_allclose(qv[i, 1:4].numpy(), tb.r_linvel[k].numpy())
        want = _rot(tb.r_quat[k].numpy()).inv().apply(tb.r_angvel[k].numpy())[0]
        np.testing.assert_allclose(qv[i, 4:7].numpy(), want, atol=1e-5)
        assert qv[i, 7].item() == tb.r_alpha_vel[k].item()
    assert (qv[:, [0, 8]] == 0).all()
    home = f32(np.arange(nq) * 1.0)
    q, _, _ = reset_state(tb, t0, nv, home, torch.tensor([0, 10]))
    assert q[:, 0].tolist() == [0.0, 0.0] and q[:, 10].tolist() == [10.0, 10.0]
    np.testing.assert_array_equal(q[:, 1:10].numpy(), tb.r_qpos.numpy()[[0, 3], 1:10])
    assert torch.equal(tb.r_qpos, before)  # the table itself is untouched


# ------------------------------------------------------------------ rewards
def _perfect_inputs(W=2, T=4, F=3, J=4, S=4):
    pos, quat = f32(RNG.normal(size=(T, 3))), f32(_quats(T, 7))
    tb = SimpleNamespace(T=T, r_pos=pos, r_quat=quat, r_alpha=f32(RNG.uniform(0, 1, T)),
                         r_wrist_pos=f32(RNG.normal(size=(T, 2, 3))), r_wrist_quat=f32(_quats(2 * T, 8).reshape(T, 2, 4)),
                         r_tips=f32(RNG.normal(size=(T, 2, F, 3))), tips_valid=torch.ones(2, F, dtype=torch.bool),
                         r_kp=f32(RNG.normal(size=(T, 2, 21, 3))), kp_valid=torch.ones(2, 21, dtype=torch.bool),
                         r_finger_ctrl=f32(RNG.normal(size=(T, J))), joint_ranges=torch.ones(J),
                         r_contacts=torch.cat([torch.zeros(T, S, 3), -torch.ones(T, S, 1)], -1),
                         slot_side=torch.tensor([0, 0, 1, 1]), finger_act=[[0, 1], [2, 3]])
    t = torch.tensor([1, 3])
    obj = SimpleNamespace(pos=pos[t], quat=quat[t], alpha=tb.r_alpha[t])
    hands = SimpleNamespace(wpos=tb.r_wrist_pos[t], wquat=tb.r_wrist_quat[t], tips=tb.r_tips[t], kp=tb.r_kp[t])
    prev = {"tips": tb.r_tips[t - 1], "wpos": tb.r_wrist_pos[t - 1], "wquat": tb.r_wrist_quat[t - 1]}
    contacts = {"acc_pos": torch.zeros(W, S, 2, 3), "acc_w": torch.zeros(W, S, 2), "pair_force": torch.zeros(W, 2, 2),
                "depth": torch.zeros(W, 2)}
    return tb, t, obj, hands, tb.r_finger_ctrl[t], contacts, prev


def test_reward_terms_of_perfect_tracking_and_of_known_offsets():
    tb, t, obj, hands, fingers, contacts, prev = _perfect_inputs()
    a = torch.zeros(2, 5)
    terms, info = reward_terms(tb, t, obj, hands, fingers, contacts, a, prev)
    for k in ("task", "imitation", "joint_ref", "contact", "motion"):
        np.testing.assert_allclose(terms[k].numpy(), 1.0, atol=1e-5, err_msg=k)
    for k in ("high_force", "action", "penetration"):
        assert (terms[k] == 0).all(), k
    assert "cws" not in terms and info["step"].tolist() == [1, 3]
    np.testing.assert_allclose(info["pos_err"].numpy(), 0.0, atol=1e-6)
    # 2 cm object offset, a keypoint offset (only the "keypoints" variant sees it), actions, depth
    obj.pos = obj.pos + f32([0.0, 0.02, 0.0])
    hands.kp = hands.kp + 0.01
    contacts["depth"] = f32([[0.003, -0.01], [0.0, 0.002]])
    a = torch.full((2, 5), 0.5)
    terms, info = reward_terms(tb, t, obj, hands, fingers, contacts, a, prev)
    np.testing.assert_allclose(info["pos_err"].numpy(), 0.02, atol=1e-6)
    np.testing.assert_allclose(terms["task"].numpy(), np.exp(-10 * 0.02), rtol=1e-5)
    np.testing.assert_allclose(terms["imitation"].numpy(), 1.0, atol=1e-5)
    np.testing.assert_allclose(terms["action"].numpy(), 0.25)
    np.testing.assert_allclose(terms["penetration"].numpy(), [0.003, 0.002], atol=1e-7)
    terms, _ = reward_terms(tb, t, obj, hands, fingers, contacts, a, prev, imitation_points="keypoints")
    np.testing.assert_allclose(terms["imitation"].numpy(), 0.5 + 0.5 * np.exp(-20 * 0.01 * np.sqrt(3)), rtol=1e-5)


# ------------------------------------------------------------------ the step as a sequence
def test_step_runs_the_stages_in_order(make_env):
    env = make_env(mode="baseline", field=False, nworld=2)
    env.profile = {}
    env.step(env.reference_action())
    assert list(env.profile) == ["actions", "assistance", "physics", "contacts", "rewards", "observations",
                                 "terminations", "resets"]
    imit = make_env(mode="imitator", nworld=2)
    imit.profile = {}
    imit.step(imit.reference_action())
    assert "assistance" not in imit.profile and "physics" in imit.profile
    with pytest.raises(SimulationError, match="env rewards 'nope'"):
        make_env(rewards="nope")


def test_quat_apply_is_the_quaternion_product_with_broadcasting():
    """The closed-form rotation (a few tensor operations; it was two quaternion products, ~70 kernel
    launches a call on a GPU) equals q v q* and q* v q for any q, unit or not, with q broadcast over
    vectors and the reverse, against SciPy for unit q."""
    g = np.random.default_rng(4)
    q = torch.tensor(g.normal(size=(5, 1, 4)))
    v = torch.tensor(g.normal(size=(5, 7, 3)))
    qv = torch.cat([torch.zeros_like(v[..., :1]), v], -1)
    want = R.quat_mul(R.quat_mul(q.expand(5, 7, 4), qv), R.quat_conj(q).expand(5, 7, 4))[..., 1:]
    want_inv = R.quat_mul(R.quat_mul(R.quat_conj(q).expand(5, 7, 4), qv), q.expand(5, 7, 4))[..., 1:]
    torch.testing.assert_close(R.quat_apply(q, v), want, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(R.quat_apply_inv(q, v), want_inv, rtol=1e-12, atol=1e-12)
    qu = torch.tensor(_quats(6, seed=2))
    vv = torch.tensor(g.normal(size=(3,)))
    got = R.quat_apply(qu, vv)  # one vector, six rotations
    np.testing.assert_allclose(got.numpy(), _rot(qu.numpy()).apply(vv.numpy()), atol=1e-12)
    np.testing.assert_allclose(R.quat_apply_inv(qu, got).numpy(), np.tile(vv.numpy(), (6, 1)), atol=1e-12)
