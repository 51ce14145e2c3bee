"""The record feed's message: rosbags' UInt8MultiArray CDR byte for byte, split back exactly."""

import numpy as np
import pytest

from maglev_interfaces import msgs
from maglev_interfaces.record_feed import UINT8_MULTI_ARRAY, FeedReader, pack


def _rosbags(items):
    layout = msgs.msg_class("std_msgs/msg/MultiArrayLayout")
    dim = msgs.msg_class("std_msgs/msg/MultiArrayDimension")
    data = np.frombuffer(b"".join(d for _t, d in items), dtype=np.uint8)
    msg = msgs.msg_class(UINT8_MULTI_ARRAY)(
        layout=layout(dim=[dim(label=t, size=len(d), stride=len(d)) for t, d in items],
                      data_offset=0),
        data=data,
    )  # fmt: skip
    return msgs.serialize(msg, UINT8_MULTI_ARRAY)


# labels of every length mod 4 (the padding after a string), an empty message, no message
CASES = [
    [("/a", b"x")],
    [("/ab", b"xy"), ("/abc", bytes(range(200))), ("/abcd", b""), ("/vehicle/state", b"q" * 7)],
    [(f"/t{i}" + "x" * i, bytes([i]) * (3 * i + 1)) for i in range(9)],
    [],
]


@pytest.mark.parametrize("items", CASES)
def test_pack_is_rosbags_cdr_and_unpack_gives_the_items_back(items):
    data = pack(items)
    assert data == _rosbags(items)
    m = msgs.deserialize(data, UINT8_MULTI_ARRAY)
    assert [(d.label, d.size) for d in m.layout.dim] == [(t, len(b)) for t, b in items]
    reader = FeedReader()
    assert reader.unpack(data) == items
    assert reader.unpack(data) == items  # the remembered layout


def test_a_new_layout_is_parsed_again():
    reader = FeedReader()
    a, b = [("/a", b"12"), ("/b", b"345")], [("/a", b"12"), ("/c", b"345")]
    assert reader.unpack(pack(a)) == a
    assert reader.unpack(pack(b)) == b
    longer = [("/a", b"12"), ("/b", b"3456")]  # same topics, another size
    assert reader.unpack(pack(longer)) == longer


@pytest.mark.parametrize(
    "mangle",
    [
        lambda d: d[:-1],  # cut short
        lambda d: d + b"\x00",  # one byte too many
        lambda d: b"\x00\x00\x00\x00" + d[4:],  # big-endian header
        lambda d: d[:10],  # cut inside the layout
        lambda d: b"",
    ],
)
def test_a_malformed_message_raises_valueerror(mangle):
    data = pack([("/ab", b"xy"), ("/cde", b"123")])
    fresh, warm = FeedReader(), FeedReader()
    warm.unpack(data)
    for reader in (fresh, warm):
        with pytest.raises(ValueError, match="record_feed"):
            reader.unpack(mangle(data))
