"""
Property: the stream parser recovers every valid frame from noise, in order, inventing none.

The stream interleaves noise and valid frames and is cut at random points.

Noise may contain start bytes and plausible headers. A noise chunk could in principle complete a
frame whose CRC matches by chance (1 in 65536 per false header); hypothesis runs derandomized,
so the examples are fixed and the run is reproducible; on failure it prints the shrunk example.
"""

from achord_ncds.dispenser_protocol import (Command, encode, Frame, FrameParser, MAX_PAYLOAD,
                                            Reply, START)
from hypothesis import given, settings, strategies as st

codes = st.sampled_from(list(Command) + list(Reply))
frames = st.builds(Frame, codes, st.integers(0, 255), st.binary(max_size=MAX_PAYLOAD))
# Noise rich in start bytes and valid codes, so false headers are common.
noise_byte = st.one_of(st.integers(0, 255), st.sampled_from([START, 0x01, 0x02, 0x81, 0x04]))
noise = st.lists(noise_byte, max_size=40).map(bytes)


@settings(max_examples=500, derandomize=True, deadline=None)
@given(st.lists(st.tuples(noise, frames), max_size=12), noise, st.data())
def test_every_valid_frame_is_recovered_and_none_invented(pairs, tail, data):
    stream = b''.join(chunk + encode(frame) for chunk, frame in pairs) + tail
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    parser = FrameParser()
    recovered = []
    start = 0
    for cut in cuts + [len(stream)]:
        recovered += parser.feed(stream[start:cut])
        start = cut
    recovered += parser.flush()
    assert recovered == [frame for _, frame in pairs]
    assert parser.pending == 0
