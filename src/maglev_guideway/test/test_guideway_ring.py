"""Moving system boundaries, eq. (6)-(7): ring bookkeeping, recycling, slot independence; the
compiled kernels against their numpy formulations (``guideway_oracles.py``).
"""

import copy

import guideway_oracles as oracle
import numpy as np
import pytest

from maglev_guideway.beam import Beam
from maglev_guideway.guideway import Guideway, n_required
from maglev_guideway.params import GuidewayParams
from maglev_guideway.state import GuidewayState
from maglev_guideway.subsystem import GuidewayForces, GuidewaySubsystem


@pytest.fixture(scope="module")
def beam():
    return Beam(GuidewayParams.from_yaml())


#: deflection, slope and rate at global positions from the ring's modal state (w = Σ ψ_k q_k)
rail = oracle.modal_rail


def _state_signature(gw):
    return (gw.n_states, gw.nbytes, gw.q.shape, gw.qd.shape, gw.beam_ids.shape, len(gw._disc))


def test_n_required_eq_6_7():
    assert n_required(78.0, 24.768) == 4 + 1 + 2
    assert n_required(0.0, 24.768) == 3
    assert n_required(2 * 24.768, 24.768) == 2 + 1 + 2
    with pytest.raises(ValueError, match="train_length_m"):
        n_required(-1.0, 24.768)


def test_force_train_crosses_200_beams(beam):
    L = beam.L
    offsets = -7.8 * np.arange(10)  # 10 forces over 70.2 m
    gw = Guideway.for_train(beam, -offsets[-1], first_beam=-3)
    assert gw.n_beams == n_required(70.2, L)
    gw.discretisation(2e-3)  # the step-size cache is part of the constant footprint
    sig0 = _state_signature(gw)
    v, h = 600 / 3.6, 2e-3
    F = np.full(offsets.size, 4e4)
    n_steps = int((200 * L - offsets[-1]) / (v * h)) + 1
    recycled, checked_nonzero = [], 0
    for k in range(n_steps):
        x0 = v * h * k + offsets
        before = {int(b): (gw.q[s].copy()) for s, b in enumerate(gw.beam_ids)}
        pairs = gw.update_boundaries(x0[-1])
        for old, new in pairs:
            s = gw.slot_of(new)
            assert s is not None and gw.beam_ids[s] == new
            assert not np.any(gw.q[s]) and not np.any(gw.qd[s])  # plane and at rest
            if np.abs(before[old]).max() > 0:
                checked_nonzero += 1  # the beam was vibrating when it was recycled
            w, wx, wt = rail(gw, np.linspace(new * L, (new + 1) * L, 9, endpoint=False))
            assert not np.any(w) and not np.any(wx) and not np.any(wt)
        recycled += pairs
        gw.step(h, x0, x0 + v * h, F)
        if k % 97 == 0:
            lo, hi = gw.beam_range
            assert sorted(gw.beam_ids.tolist()) == list(range(lo, hi + 1))
            pillars = np.arange(lo, hi + 2) * L
            w, _, _ = rail(gw, pillars)
            w_in, _, _ = rail(gw, pillars[:-1] + 0.5 * L)
            assert np.all(w == 0.0)  # rigid pillars: exactly zero at every pillar b L
            # just left of each pillar the deflection tends to zero continuously
            w_left, _, _ = rail(gw, pillars[1:-1] - 1e-6)
            assert np.all(np.abs(w_left) <= 1e-5 * max(np.abs(w_in).max(), 1e-12))
            if k > 1000:
                assert np.abs(w_in).max() > 1e-4  # loaded beams do deflect
        assert _state_signature(gw) == sig0
    print(
        f"\nring of {gw.n_beams} beams, {gw.n_states} states, {gw.nbytes} bytes; "
        f"{len(recycled)} recycles over {n_steps} steps, front at {(v * h * n_steps) / L:.1f} L"
    )
    assert gw.beam_range[0] >= 196
    assert len(recycled) >= 196 and checked_nonzero >= 190
    assert [o for o, _ in recycled] == list(range(-3, -3 + len(recycled)))


def test_response_independent_of_ring_slot(beam):
    """Two rings of different size and start: every beam held by both has identical modal state."""
    L = beam.L
    offsets = -np.array([0.0, 3.1, 9.3, 20.0, 31.0])
    F = np.array([3e4, 5e4, 4e4, 6e4, 2e4])
    a = Guideway.for_train(beam, 31.0, first_beam=-2)
    b = Guideway(beam, n_required(31.0, L) + 3, first_beam=-4, extra_behind=1)
    v, h = 450 / 3.6, 1e-3
    differ = 0
    for k in range(int(12 * L / (v * h))):
        x0 = v * h * k + offsets
        a.update_boundaries(x0[-1])
        b.update_boundaries(x0[-1])
        a.step(h, x0, x0 + v * h, F)
        b.step(h, x0, x0 + v * h, F)
        common = np.intersect1d(a.beam_ids, b.beam_ids)
        sa = np.array([a.slot_of(i) for i in common])
        sb = np.array([b.slot_of(i) for i in common])
        differ += int(np.any(sa != sb))
        assert np.allclose(a.q[sa], b.q[sb], rtol=1e-12, atol=1e-18)
        assert np.allclose(a.qd[sa], b.qd[sb], rtol=1e-12, atol=1e-16)
        x = np.linspace(x0[-1], x0[0] + 10.0, 41)
        assert np.allclose(rail(a, x)[0], rail(b, x)[0], rtol=1e-12, atol=1e-18)
    assert differ > 100  # the beams really sat in different slots


def test_rail_ahead_behind_and_consistency(beam):
    L = beam.L
    gw = Guideway(beam, 4, first_beam=2)
    x = np.array([2.3 * L, 3.7 * L])
    for _ in range(50):
        gw.step(1e-3, x, x, [1e5, 2e5])
    # ahead of the ring: plane and at rest
    assert rail(gw, [6.5 * L])[0][0] == 0.0 and gw.midspan_deflection(9) == 0.0
    assert gw.midspan_deflection(1) is None
    with pytest.raises(ValueError, match="behind the ring"):
        gw.nodal_loads([1.9 * L], [1.0])
    with pytest.raises(ValueError, match="ahead of the ring"):
        gw.step(1e-3, [6.1 * L], [6.1 * L], [1.0])
    # nodal coordinates agree with the interpolation at the nodes, phi = -dw/dx
    nod = gw.nodal_coordinates()
    for s, b in enumerate(gw.beam_ids):
        xn = b * L + np.linspace(0, L, beam.n_nodes)
        xn[-1] = np.nextafter(xn[-1], -np.inf)  # the pillar belongs to the next beam
        w, wx, _ = rail(gw, xn)
        assert np.allclose(w, nod[s, :, 0], atol=1e-15)
        assert np.allclose(-wx[:-1], nod[s, :-1, 1], rtol=1e-9, atol=1e-15)
    ns = gw.nodal_state()
    assert ns.shape == (4, beam.n_nodes, 4)
    np.testing.assert_allclose(ns[..., :2], nod, rtol=1e-15, atol=1e-20)
    xs = gw.beam_ids[0] * L + np.array([0.1, 0.37, 0.8]) * L
    wt_nodes = beam.interpolate(ns[0, :, 2:], xs - gw.beam_ids[0] * L)[0]
    assert np.allclose(wt_nodes, rail(gw, xs)[2], rtol=1e-12)
    assert np.abs(ns[..., 2]).max() > 0
    assert gw.midspan_deflection(2) == pytest.approx(rail(gw, [2.5 * L])[0][0], rel=1e-12)
    # nodal loads per slot equal the single-beam loads
    p = gw.nodal_loads(x, [1e5, 2e5])
    s2 = gw.slot_of(2)
    assert np.allclose(p[s2], beam.nodal_loads([0.3 * L], [1e5]))
    assert np.allclose(p.sum(axis=(0, 1))[0], 3e5)


def test_boundary_force_belongs_to_exactly_one_beam(beam):
    L = beam.L
    gw = Guideway(beam, 3, first_beam=0)
    p = gw.nodal_loads([L], [1.0])
    s0, s1 = gw.slot_of(0), gw.slot_of(1)
    assert p[s0].sum() == 0.0
    assert p[s1, 0, 0] == 1.0 and p[s1, 1:, :].sum() == 0.0


def test_far_jump_recycles_whole_ring(beam):
    gw = Guideway(beam, 5, first_beam=0)
    gw.q[:] = 1.0
    pairs = gw.update_boundaries(100 * beam.L + 1.0)
    assert len(pairs) == 5 and gw.beam_range == (100, 104)
    assert not np.any(gw.q)
    assert gw.update_boundaries(50.0) == []  # never moves backwards


def test_compiled_rail_interpolation_equals_numpy(beam):
    """GuidewayState.rail_at (numba loop) = its numpy formulation, at nodes, inside elements, off
    the ring; read-only inputs give the same numbers; the nodal route equals the modal one.
    """
    L = beam.L
    gw = Guideway(beam, 4, first_beam=2)
    x = np.array([2.3 * L, 3.7 * L, 4.1 * L])
    for _ in range(80):
        gw.step(1e-3, x, x, [1e5, 2e5, 1.5e5])
    st = GuidewayState(
        beam_ids=np.array(gw.beam_ids),
        span_m=L,
        n_elements=beam.n_elements,
        nodal=gw.nodal_state(),
    )
    rng = np.random.default_rng(2)
    xs = np.concatenate(
        [
            rng.uniform(1.0 * L, 7.5 * L, 400),  # incl. beams at rest
            (2 + np.arange(4 * beam.n_elements + 1) / beam.n_elements) * L,
        ]
    )  # every node
    got, ref = st.rail_at(xs), oracle.rail_at(st, xs)
    for a, b in zip(got, ref):
        assert a.shape == xs.shape
        assert np.abs(a - b).max() <= 1e-15 * np.abs(b).max()
    assert np.abs(ref[0]).max() > 1e-4 and np.count_nonzero(ref[0] == 0.0) > 0
    m2 = st.rail_at(xs[:400].reshape(2, -1))[0]
    assert m2.shape == (2, 200) and np.array_equal(m2.ravel(), got[0][:400])
    frozen = GuidewayState(st.beam_ids.copy(), L, beam.n_elements, st.nodal.copy())
    xs_ro = xs.copy()
    for a in (frozen.nodal, frozen.beam_ids, xs_ro):  # as decoded messages: read-only
        a.flags.writeable = False
    assert all(np.array_equal(a, b) for a, b in zip(frozen.rail_at(xs_ro), got))
    on = xs >= 2.0 * L  # the modal route has no beams behind
    for a, b in zip(got, oracle.modal_rail(gw, xs[on])):
        assert np.abs(a[on] - b).max() <= 1e-12 * np.abs(b).max()


def test_compiled_step_equals_numpy_modal_loads(beam):
    """Guideway.step (numba loop) = the exact FOH update with the numpy modal loads."""
    L = beam.L
    gw = Guideway(beam, 5, first_beam=0)
    ref = Guideway(beam, 5, first_beam=0)
    rng = np.random.default_rng(4)
    h = 1e-3
    x = np.sort(rng.uniform(0.2 * L, 3.9 * L, 48))
    x[0] = 1.0 * L  # exactly on a pillar
    F = rng.uniform(2e4, 5e4, 48)
    for k in range(120):
        x1 = x + 0.17  # 170 m/s; forces cross pillars
        gw.step(h, x, x1, F)
        oracle.foh_step(ref, h, *oracle.modal_step_loads(ref, x, x1, F))
        x = x1
    assert np.abs(gw.q - ref.q).max() <= 1e-13 * np.abs(ref.q).max()
    assert np.abs(gw.qd - ref.qd).max() <= 1e-13 * np.abs(ref.qd).max()
    assert np.abs(ref.q).max() > 0
    with pytest.raises(ValueError, match="x0/x1"):
        gw.step(h, [np.nan], [0.5], [1.0])
    q_before = gw.q.copy()
    with pytest.raises(ValueError, match="ahead of the ring"):
        gw.step(h, [0.5 * L, 9.5 * L], [0.6 * L, 9.6 * L], [1.0, 1.0])
    assert np.array_equal(gw.q, q_before)  # a rejected step changes nothing


def test_compiled_nodal_loads_equal_numpy(beam):
    """Guideway.nodal_loads (numba loop) = its numpy formulation (eq. 4-5), pillars included."""
    L = beam.L
    gw = Guideway(beam, 5, first_beam=1)
    rng = np.random.default_rng(8)
    x = np.concatenate([rng.uniform(1.0 * L, 6.0 * L - 1e-9, 300), [2.0 * L, 3.0 * L, 1.0 * L]])
    F = rng.uniform(-5e4, 5e4, x.size)
    got, ref = gw.nodal_loads(x, F), oracle.nodal_loads(gw, x, F)
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    assert got[..., 0].sum() == pytest.approx(F.sum(), rel=1e-12)
    with pytest.raises(ValueError, match="ahead of the ring"):
        gw.nodal_loads([6.5 * L], [1.0])


def test_midspan_rate_equals_rail_rate(beam):
    from maglev_guideway.subsystem import GuidewaySubsystem

    gw = Guideway(beam, 4, first_beam=0)
    sub = GuidewaySubsystem(gw, 1e-3)
    x = np.array([0.4, 1.3, 2.2]) * beam.L
    for _ in range(40):
        gw.step(1e-3, x, x, [1e5, 2e5, 1e5])
    ids, w, wt = sub.midspan_with_rate()
    w_r, _, wt_r = rail(gw, (ids + 0.5) * beam.L)
    assert np.allclose(w, w_r, rtol=1e-12, atol=0) and np.allclose(
        wt, wt_r, rtol=1e-12, atol=1e-18
    )
    assert np.abs(wt).max() > 0


def _drive(sub, k, x_front, offsets, F, v):
    """One protocol step of a guideway subsystem under forces at ``x_front + offsets``."""
    sub.output(k)
    sub.advance(k, GuidewayForces(k, x_front + offsets, v, F))


def test_set_state_continues_like_advance(beam):
    """A ring integrated elsewhere (here: a copy stepped by Guideway.step) and handed over with
    set_state evolves exactly as the subsystem's own advance, recycling included.
    """
    L, h, v = beam.L, 1e-3, 500 / 3.6
    offsets = -np.array([0.0, 7.0, 19.0, 30.0])
    F = np.array([4e4, 3e4, 5e4, 2e4])
    a = GuidewaySubsystem(Guideway.for_train(beam, 30.0, first_beam=-2), h, rigid_before_m=0.0)
    b = GuidewaySubsystem(Guideway.for_train(beam, 30.0, first_beam=-2), h, rigid_before_m=0.0)
    for k in range(int(3 * L / (v * h))):
        x0 = v * h * k + offsets
        _drive(a, k, v * h * k, offsets, F, v)
        ext = copy.deepcopy(b.gw)  # the "external integrator"
        on = x0 + v * h >= 0.0
        ext.step(h, np.maximum(x0[on], 0.0), x0[on] + v * h, F[on])
        b.output(k)
        b.set_state(k + 1, ext.q, ext.qd, float(np.min(x0 + v * h)))
        oa, ob = a.output(k + 1), b.output(k + 1)
        assert np.array_equal(oa.beam_ids, ob.beam_ids) and np.array_equal(oa.nodal, ob.nodal)
    assert a.recycled == b.recycled > 0
    assert a.k == b.k


def test_set_state_copies_a_ring_into_a_fresh_subsystem(beam):
    """Advance one subsystem, copy its modal state into a fresh one: identical outputs after."""
    L, h, v = beam.L, 1e-3, 300 / 3.6
    offsets = -np.array([0.0, 11.0])
    F = np.array([6e4, 6e4])
    make = lambda: GuidewaySubsystem(Guideway.for_train(beam, 11.0, first_beam=0), h)  # noqa: E731
    a = make()
    for k in range(50):  # still on the ring's first beams
        _drive(a, k, 11.0 + v * h * k, offsets, F, v)
    b = make()
    b.set_state(a.k, a.gw.q, a.gw.qd, 11.0 + v * h * a.k + offsets.min())
    for k in range(a.k, a.k + int(2 * L / (v * h))):  # now across recycling
        oa, ob = a.output(k), b.output(k)
        assert np.array_equal(oa.nodal, ob.nodal) and np.array_equal(oa.beam_ids, ob.beam_ids)
        _drive(a, k, 11.0 + v * h * k, offsets, F, v)
        _drive(b, k, 11.0 + v * h * k, offsets, F, v)
    assert a.recycled == b.recycled > 0
    q = a.gw.q.copy()
    with pytest.raises(ValueError, match="shape"):
        b.set_state(a.k, q[:-1], a.gw.qd, 0.0)
    rigid = GuidewaySubsystem(Guideway.for_train(beam, 11.0), h, rigid=True)
    rigid.set_state(7, q, q, 0.0)  # a rigid track: only k moves
    assert rigid.k == 7 and not np.any(rigid.output(7).nodal)
