"""The fast JointState codec: rosbags' CDR byte for byte, and it rejects any other layout."""

import numpy as np
import pytest

from maglev_interfaces import msgs
from maglev_interfaces.codec import JointStateCodec


@pytest.mark.parametrize(
    "names,fields",
    [
        (["x"], ("position",)),
        (["s0_m00_h0", "s0_m00_h1", "b"], ("position", "velocity")),
        (
            [f"slot{i}/n{j:02d}/w" for i in range(3) for j in range(11)],
            ("position", "velocity", "effort"),
        ),
        (["a", "bb", "ccc"], ("effort",)),
    ],
)
def test_fast_jointstate_codec_is_rosbags_cdr_and_rejects_other_layouts(names, fields):
    rng = np.random.default_rng(len(names))
    c = JointStateCodec(names, fields)
    arrays = {f: rng.normal(size=len(names)) for f in fields}
    t = 12_345_678_901
    ref = msgs.serialize(msgs.joint_state(t, names, **arrays), msgs.JOINT_STATE)
    assert c.encode(t, *[arrays[f] for f in c.fields]) == ref
    d = c.decode(ref)
    assert d.t_ns == t
    for f in fields:
        np.testing.assert_array_equal(getattr(d, f), arrays[f])
    others = [
        JointStateCodec(names[:-1] + [names[-1] + "x"], fields),  # another name
        JointStateCodec(names[:-1] + [names[-1][:-1] + "Z"], fields),  # same length, other name
        JointStateCodec(
            names,
            tuple(f for f in ("position", "velocity", "effort") if f not in fields)
            or ("velocity",),
        ),
    ]
    for o in others:
        data = o.encode(t, *[np.ones(o.n) for _ in o.fields])
        with pytest.raises(ValueError, match="topic contract"):
            c.decode(data)


def test_one_bytes_object_is_decoded_once_into_read_only_arrays():
    """The in-process bus hands one bytes object to every subscriber: the shared codec of a
    layout (topics.codec) decodes it once; its arrays are read-only views, so no subscriber can
    change another's input; equal bytes in another object are decoded anew.
    """
    from maglev_interfaces import topics as T

    names = ["a", "b", "c"]
    c = T.codec(T.T_GAP_GMU, names)
    assert T.codec(T.T_GAP_GMU, list(names)) is c  # one instance per layout and process
    data = c.encode(7_000_000, np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]))
    first = c.decode(data)
    assert c.decode(data) is first
    again = c.decode(bytes(bytearray(data)))
    assert again is not first and np.array_equal(again.position, first.position)
    for a in (first.position, first.velocity, first.effort):
        assert not a.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            a[...] = 0.0
    np.testing.assert_array_equal(first.velocity, [4.0, 5.0, 6.0])


def test_a_mutable_buffer_is_copied_before_decoding():
    c = JointStateCodec(["a", "b"], ("position",))
    buf = bytearray(c.encode(0, np.array([1.0, 2.0])))
    d = c.decode(buf)
    buf[-8:] = np.array([9.0]).tobytes()  # the caller reuses its buffer
    np.testing.assert_array_equal(d.position, [1.0, 2.0])
    assert not d.position.flags.writeable


# the overflowing sums warn (numpy's RuntimeWarning); that is a case under test
@pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning", "ignore:invalid value encountered:RuntimeWarning"
)
@pytest.mark.parametrize("n", [1, 2, 3, 17, 48])
@pytest.mark.parametrize(
    "fields",
    [
        ("position",),
        ("velocity",),
        ("effort",),
        ("position", "velocity"),
        ("position", "effort"),
        ("velocity", "effort"),
        ("position", "velocity", "effort"),
    ],
)
def test_the_decoded_finite_verdict_is_exact_for_every_layout(n, fields):
    """``finite`` comes from one reduction over the bytes that hold every array (their element
    counts and padding between them): True for finite arrays of every layout (so the counts and
    padding read as finite), False as soon as any element of any field is not, or when the sum
    overflows (the validator then checks the arrays: it proves nothing either way).
    """
    c = JointStateCodec([f"j{i}" for i in range(n)], fields)
    rng = np.random.default_rng(n)
    arrays = [rng.normal(size=n) * 1e3 for _ in c.fields]
    d = c.decode(c.encode(7, *arrays))
    assert d.finite is True
    for got, want in zip([getattr(d, f) for f in c.fields], arrays):
        np.testing.assert_array_equal(got, want)
        assert not got.flags.writeable
    for other in set(("position", "velocity", "effort")) - set(c.fields):
        assert getattr(d, other).size == 0
    for i, f in enumerate(c.fields):
        for bad in (np.nan, np.inf, -np.inf):
            a = [x.copy() for x in arrays]
            a[i][n - 1] = bad
            assert c.decode(c.encode(8, *a)).finite is False, (f, bad)
    huge = [np.full(n, 1e308) for _ in c.fields]
    if n * len(c.fields) > 1:
        assert c.decode(c.encode(9, *huge)).finite is False  # overflow: unknown, not infinite


def test_encode_takes_any_float_sequence_of_the_length_and_refuses_others():
    """Strided views, lists and integer arrays encode as their float64 values; a wrong number
    of arrays or a wrong length is refused naming the fields.
    """
    c = JointStateCodec(["a", "b"], ("position", "velocity"))
    x = np.arange(4.0)[::2]  # not contiguous
    ref = msgs.serialize(
        msgs.joint_state(
            5, ["a", "b"], position=np.array([0.0, 2.0]), velocity=np.array([1.0, 2.0])
        ),
        msgs.JOINT_STATE,
    )
    assert c.encode(5, x, [1, 2]) == c.encode(5, x, np.array([1, 2])) == ref
    with pytest.raises(ValueError, match=r"expected 2 arrays \(position, velocity\), got 1"):
        c.encode(5, x)
    with pytest.raises(ValueError, match=r"velocity: expected shape \(2,\), got \(3,\)"):
        c.encode(5, x, np.zeros(3))


@pytest.mark.parametrize("frame_id", ["", "a", "maglev/train", "x" * 13])
def test_a_frame_id_is_part_of_the_layout(frame_id):
    """The codec of a topic with a frame_id encodes rosbags' bytes and decodes only its own."""
    c = JointStateCodec(["a", "b"], ("position",), frame_id=frame_id)
    ref = msgs.serialize(
        msgs.joint_state(3, ["a", "b"], frame_id=frame_id, position=np.array([1.0, 2.0])),
        msgs.JOINT_STATE,
    )
    assert c.encode(3, np.array([1.0, 2.0])) == ref
    np.testing.assert_array_equal(c.decode(ref).position, [1.0, 2.0])
    other = JointStateCodec(["a", "b"], ("position",), frame_id=frame_id + "z")
    with pytest.raises(ValueError, match="topic contract"):
        c.decode(other.encode(3, np.array([1.0, 2.0])))


def test_a_block_holds_each_message_as_encode_gives_it():
    """CdrBlock: every message of the block, arrays put in place and stamped at data(), equals
    JointStateCodec.encode's bytes (special values included); puts overwrite the last step's.
    """
    from maglev_interfaces.codec import CdrBlock

    rng = np.random.default_rng(3)
    codecs = {
        "/a": JointStateCodec(["x"], ("position",)),
        "/b": JointStateCodec([f"n{i}" for i in range(7)], ("position", "velocity", "effort")),
        "/c": JointStateCodec(["ab", "cde", "f"], ("velocity", "effort")),
    }
    block = CdrBlock(codecs)
    assert [t for t, _s, _n in block.layout] == list(codecs)
    for t_ns in (0, 1_000_000_007, 12_345_678_901):
        arrays = {t: [rng.normal(size=c.n) for _ in c.fields] for t, c in codecs.items()}
        arrays["/b"][1][:4] = [np.inf, -0.0, np.nan, -np.inf]
        arrays["/c"][0] = list(arrays["/c"][0])  # a list is taken as encode takes it
        for t, arrs in arrays.items():
            block.put(t, *arrs)
        data = block.data(t_ns)
        for t, start, size in block.layout:
            assert data[start : start + size] == codecs[t].encode(t_ns, *arrays[t]), t
    with pytest.raises(ValueError, match="expected 3 arrays"):
        block.put("/b", np.zeros(7))
    with pytest.raises(ValueError, match=r"expected shape \(7,\)"):
        block.put("/b", np.zeros(7), np.zeros(6), np.zeros(7))
    with pytest.raises(ValueError, match=r"expected shape \(1,\)"):
        block.put("/a", 1.0)  # a scalar is not broadcast
