"""The Foxglove scene's geometry (a pure function: data in, entities out) and its messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_app.foxglove import scene as S
from maglev_app.foxglove.scene_msgs import scene_update
from maglev_app.foxglove.sources import scene_model
from maglev_cosim.bringup import build_vehicle
from maglev_cosim.scenario import Scenario
from maglev_guideway.irregularity import load_profile
from maglev_guideway.state import GuidewayState
from maglev_interfaces import msgs
from maglev_interfaces import topics as T

SPAN, N_EL = 24.768, 24


@pytest.fixture(scope="module")
def geom() -> S.VehicleGeometry:
    mech, _ = build_vehicle(Scenario())
    return S.VehicleGeometry.from_mechanics(mech)


def cubic_ring(ids, a=1e-7, b=-3e-6, c=2e-5, d=1e-3) -> GuidewayState:
    """Beams whose nodal values sample w(x) = a x^3 + b x^2 + c x + d (x local to each beam),
    with φ = -w'(x): cubic Hermite interpolation reproduces it exactly (eq. 2-3).
    """
    xl = np.linspace(0.0, SPAN, N_EL + 1)
    w = a * xl**3 + b * xl**2 + c * xl + d
    phi = -(3 * a * xl**2 + 2 * b * xl + c)
    nodal = np.zeros((len(ids), N_EL + 1, 4))
    nodal[:, :, 0], nodal[:, :, 1] = w, phi
    return GuidewayState(np.asarray(ids, dtype=np.int64), SPAN, N_EL, nodal)


def frame(geom, rail=None, x_front=250.0, z=None, q=None) -> S.SceneFrame:
    n = len(geom.half_magnet_names)
    return S.SceneFrame(
        t_ns=1_500_000_000,
        rail=rail if rail is not None else cubic_ring([7, 8, 9, 10, 11, 12, 13], 0, 0, 0, 0),
        x_front_m=x_front,
        speed_m_s=600 / 3.6,
        q=np.zeros(76) if q is None else q,
        z_fap_m=np.full(n, geom.s_des_m) if z is None else z,
    )


def entity(ents, eid) -> S.Entity:
    return next(e for e in ents if e.id == eid)


def test_geometry_of_the_default_vehicle(geom):
    assert len(geom.half_magnet_names) == 48 and geom.section_names == (
        "end_front",
        "mid",
        "end_rear",
    )
    assert geom.half_magnet_names.index("s2_m07_h2") == 47
    # the halves of a magnet together are as long as the magnet (bow: 3 halves of 4.644 m)
    assert np.isclose(geom.half_length_m[:3].sum(), 4.644)
    assert np.isclose(geom.half_length_m[3:5].sum(), 3.096)
    assert geom.carbody_dofs.shape == (3, 2) and geom.s_des_m == 0.01


def test_beams_are_the_hermite_interpolation_of_the_nodal_values_times_scale(geom):
    a, b, c, d = 1e-7, -3e-6, 2e-5, 1e-3
    rail = cubic_ring([7, 8, 9, 10, 11, 12, 13], a, b, c, d)
    x_front, scale = 250.0, 100.0
    ents = S.build_scene(geom, frame(geom, rail, x_front), scale=scale, samples_per_element=3)
    beams = entity(ents, "guideway/beams")
    assert beams.metadata["beams"] == "7,8,9,10,11,12,13,14"  # the ring and one beam ahead
    for k, band in enumerate(beams.bands[:7]):
        xg = band.lower[:, 0] + x_front
        xl = xg - (7 + k) * SPAN
        assert band.lower.shape == (3 * N_EL + 1, 3)
        assert np.allclose(xl[[0, -1]], [0.0, SPAN])
        w = a * xl**3 + b * xl**2 + c * xl + d
        np.testing.assert_allclose(band.lower[:, 2], -scale * w, rtol=0, atol=1e-10)
        np.testing.assert_allclose(band.upper[:, 2] - band.lower[:, 2], S.BEAM_DEPTH_M)
        assert band.triangles().shape == (2 * 3 * N_EL, 3, 3)
    # the beam ahead of the ring is at rest
    assert np.all(beams.bands[7].lower[:, 2] == 0.0)


def test_pillars_stand_at_every_support_relative_to_the_nose(geom):
    ents = S.build_scene(geom, frame(geom, x_front=250.0))
    xs = sorted(b.center[0] for b in entity(ents, "guideway/pillars").boxes)
    np.testing.assert_allclose(xs, np.arange(7, 16) * SPAN - 250.0)


def test_magnets_at_their_height_coloured_by_gap_error(geom):
    n = len(geom.half_magnet_names)
    rel = np.linspace(0.0, 0.6, n)
    z = geom.s_des_m * (1.0 + rel)  # rigid, flat beams: the gap is z itself
    ents = S.build_scene(geom, frame(geom, z=z), scale=100.0)
    mags = entity(ents, "vehicle/magnets").boxes
    assert len(mags) == n
    tops = np.array([m.center[2] + 0.5 * m.size[2] for m in mags])
    np.testing.assert_allclose(tops, -100.0 * z)
    np.testing.assert_allclose([m.center[0] for m in mags], geom.fap_x_m)
    colors = np.array([m.color for m in mags])
    np.testing.assert_allclose(colors[0], [0, 1, 0, 1])  # no error: green
    assert np.allclose(colors[rel >= 0.5], [1, 0, 0, 1])  # >= 50 %: red
    np.testing.assert_allclose(S.gap_error_color(0.25), [1, 1, 0, 1])  # half way: yellow
    assert entity(ents, "vehicle/magnets").metadata["worst_half_magnet"] == "s2_m07_h2"


def test_gap_is_z_minus_the_rail_under_the_magnet(geom):
    rail = cubic_ring([7, 8, 9, 10, 11, 12, 13], d=0.002)
    z = np.full(len(geom.half_magnet_names), 0.012)
    s, rel = S.magnet_gaps(geom, frame(geom, rail, z=z))
    np.testing.assert_allclose(s, 0.012 - rail.rail_at(250.0 + geom.fap_x_m)[0])
    np.testing.assert_allclose(rel, np.abs(s - 0.01) / 0.01)


def test_sections_heave_and_pitch_nose_up(geom):
    q = np.zeros(76)
    iz, ith = geom.carbody_dofs[1]
    q[iz], q[ith] = 0.004, 1e-4  # 4 mm down, nose up
    ents = S.build_scene(geom, frame(geom, q=q), scale=100.0)
    sec = entity(ents, "vehicle/sections")
    mid = sec.boxes[1]
    assert math.isclose(
        mid.center[2], S.CARBODY_BOTTOM_M + 0.5 * S.CARBODY_HEIGHT_M - 0.4, abs_tol=1e-12
    )
    assert math.isclose(mid.pitch_rad, 100.0 * 1e-4)
    # the quaternion turns the box's front end up (z up in the display frame)
    x, y, zq, w = S.pitch_quaternion(mid.pitch_rad)
    v = np.array([1.0, 0.0, 0.0])
    u = np.array([x, y, zq])
    rotated = v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))
    assert rotated[2] > 0
    assert [lb.text for lb in sec.labels] == ["s0 end_front", "s1 mid", "s2 end_rear"]


def test_labels_show_the_scale_and_time(geom):
    ents = S.build_scene(geom, frame(geom), scale=50.0)
    texts = [lb.text for lb in entity(ents, "labels").labels]
    assert "x50" in texts[0] and "t = 1.500 s" in texts[1] and "600 km/h" in texts[1]


def test_bad_inputs_are_refused(geom):
    with pytest.raises(ValueError, match="scale"):
        S.build_scene(geom, frame(geom), scale=0.0)
    with pytest.raises(ValueError, match="--scenario"):
        S.build_scene(geom, frame(geom, z=np.full(30, 0.01)))


def _messages(t_ns, rail: GuidewayState, q, z) -> dict[str, bytes]:
    n_slots, nn = len(rail.beam_ids), rail.n_elements + 1
    js = {
        T.T_NODAL: msgs.joint_state(
            t_ns,
            T.nodal_names(n_slots, nn),
            rail.nodal[:, :, 0:2].reshape(-1),
            rail.nodal[:, :, 2:4].reshape(-1),
        ),
        T.T_RING: msgs.joint_state(
            t_ns,
            T.slot_names(n_slots),
            rail.beam_ids.astype(float),
            rail.beam_ids * rail.span_m,
        ),
        T.T_STATE: msgs.joint_state(
            t_ns, [f"d{i}" for i in range(len(q) - 1)] + ["x_front"], q, np.append(q[:-1], 9.0)
        ),
        T.T_MOTION_FAP: msgs.joint_state(t_ns, [f"h{i}" for i in range(len(z))], z, 0 * z),
    }
    return {t: msgs.serialize(m, msgs.JOINT_STATE) for t, m in js.items()}


def test_a_frame_decodes_from_the_topics_cdr(geom):
    rail = cubic_ring([3, 4, 5])
    q = np.append(np.linspace(0, 1e-3, 76), 80.0)
    z = np.linspace(0.009, 0.011, 48)
    fr = S.frame_from_cdr(_messages(33_000_000, rail, q, z))
    assert fr.t_ns == 33_000_000 and fr.x_front_m == 80.0 and fr.speed_m_s == 9.0
    assert fr.rail.span_m == pytest.approx(SPAN) and fr.rail.n_elements == N_EL
    np.testing.assert_array_equal(fr.rail.beam_ids, [3, 4, 5])
    np.testing.assert_array_equal(fr.rail.nodal, rail.nodal)
    np.testing.assert_array_equal(fr.q, q[:-1])
    np.testing.assert_array_equal(fr.z_fap_m, z)
    with pytest.raises(ValueError, match="lacks"):
        S.frame_from_cdr({T.T_NODAL: b""})


def test_the_scene_draws_the_rail_with_the_runs_built_geometry(geom, tmp_path):
    """A run with an irregularity: the scene model of its scenario carries the geometry, the
    decoded rail adds it, and the magnets' gaps are measured from that rail.
    """
    cfg = tmp_path / "scenario.yaml"
    cfg.write_text("irregularity: tve\n")
    model = scene_model(cfg)
    assert model.rail_geometry is not None and model.rail_geometry.irr == load_profile("tve")
    assert scene_model(None).rail_geometry is None
    rail = cubic_ring([8, 9, 10, 11, 12, 13])
    q = np.append(np.zeros(76), 250.0)
    z = np.full(48, 0.012)
    fr = S.frame_from_cdr(_messages(0, rail, q, z), geometry=model.rail_geometry)
    x = 250.0 + geom.fap_x_m
    s, _rel = S.magnet_gaps(geom, fr)
    want = 0.012 - rail.rail_at(x)[0] - model.rail_geometry.rail_at(x)[0]
    np.testing.assert_allclose(s, want, atol=1e-15)
    assert np.abs(model.rail_geometry.rail_at(x)[0]).max() > 1e-4


def test_scene_update_carries_every_entity_and_primitive(geom):
    pb = pytest.importorskip("google.protobuf")
    del pb
    from foxglove.messages import SceneUpdate
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    ents = S.build_scene(geom, frame(geom))
    update = scene_update(ents, 1_500_000_000)
    schema = SceneUpdate.get_schema()
    assert (schema.name, schema.encoding) == ("foxglove.SceneUpdate", "protobuf")
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
    msg = cls.FromString(update.encode())
    got = {e.id: e for e in msg.entities}
    assert list(got) == [e.id for e in ents]
    mags = got["vehicle/magnets"]
    assert len(mags.cubes) == 48 and mags.frame_id == S.FRAME_ID
    assert mags.timestamp.seconds == 1 and mags.timestamp.nanos == 500_000_000
    assert len(got["guideway/beams"].triangles) == 8 and len(got["guideway/beams"].lines) == 8
    assert len(got["guideway/pillars"].cubes) == 9
    assert "x100" in got["labels"].texts[0].text
    beam0 = entity(ents, "guideway/beams").bands[0]
    assert len(got["guideway/beams"].triangles[0].points) == 3 * len(beam0.triangles())
