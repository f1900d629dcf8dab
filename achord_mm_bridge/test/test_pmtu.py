"""The path MTU state machine (pmtu.py) on its own: probes acknowledged, lost, too big."""

from achord_mm_bridge.pmtu import BLACK_HOLE_LOSSES, MAX_PROBES, PathMtu, State
import pytest

BASE, MAX = 1200, 1472
TIMEOUT = 0.2


class Path:
    """A path that carries datagrams up to `mtu` bytes and answers probes at once."""

    def __init__(self, mtu: int, *, local_mtu: int | None = None) -> None:
        self.mtu = mtu
        self.local_mtu = local_mtu  # above it the local stack refuses (EMSGSIZE)
        self.now = 0.0
        self.probed: list[int] = []

    def run(self, pmtu: PathMtu, *, steps: int = 200) -> None:
        """Let `pmtu` probe until it wants nothing (a lost probe times out, peer heard)."""
        for _ in range(steps):
            size = pmtu.poll(self.now, self.now)
            if size is None:
                event = pmtu.next_event(self.now, self.now)
                if event == float('inf') or event > self.now + 10:
                    return
                self.now = max(self.now, event)
                continue
            self.probed.append(size)
            if self.local_mtu is not None and size > self.local_mtu:
                pmtu.too_big(size, self.now)
                continue
            probe_id = pmtu.sent(size, self.now, TIMEOUT)
            if size <= self.mtu:
                self.now += 0.01
                pmtu.acked(probe_id, size, self.now)
            else:
                self.now += TIMEOUT  # lost: the peer is heard (small frames cross)
        raise AssertionError('the search did not settle')


def _enabled(**kwargs) -> PathMtu:
    pmtu = PathMtu(BASE, MAX, **kwargs)
    pmtu.enable(0.0)
    return pmtu


def test_disabled_until_enabled_and_without_room_to_search():
    pmtu = PathMtu(BASE, MAX)
    assert pmtu.state is State.DISABLED and pmtu.size == BASE
    assert pmtu.poll(0.0, 0.0) is None
    same = PathMtu(BASE, BASE)
    same.enable(0.0)
    assert same.state is State.DISABLED
    with pytest.raises(ValueError):
        PathMtu(1300, 1200)


def test_base_is_confirmed_first_then_the_maximum_in_one_probe():
    pmtu = _enabled()
    assert pmtu.state is State.BASE and pmtu.size == BASE
    path = Path(1472)
    path.run(pmtu)
    assert path.probed == [BASE, MAX]
    assert pmtu.state is State.SEARCH_COMPLETE and pmtu.size == MAX
    assert pmtu.counters['probes_lost'] == 0


@pytest.mark.parametrize('mtu', [1372, 1201, 1471, 1300])
def test_binary_search_settles_on_the_exact_size(mtu):
    pmtu = _enabled()
    path = Path(mtu)
    path.run(pmtu)
    assert pmtu.state is State.SEARCH_COMPLETE
    assert pmtu.size == mtu
    # every failing size took MAX_PROBES probes, every good one one
    failing = {s for s in path.probed if s > mtu}
    assert all(path.probed.count(s) == MAX_PROBES for s in failing)
    assert len(path.probed) < 1 + MAX_PROBES * 10 + 10


def test_a_path_smaller_than_the_base_is_an_error_and_stays_at_the_base():
    pmtu = _enabled(error_retry_s=30.0)
    path = Path(1100)
    path.run(pmtu)
    assert pmtu.state is State.ERROR and pmtu.size == BASE
    assert path.probed == [BASE] * MAX_PROBES
    assert pmtu.counters['base_unconfirmed'] == 1
    # it tries again later
    assert pmtu.poll(path.now + 31.0, path.now + 31.0) == BASE
    assert pmtu.state is State.BASE


def test_a_probe_is_not_lost_while_the_peer_is_silent():
    pmtu = _enabled()
    assert pmtu.poll(0.0, 0.0) == BASE
    pmtu.sent(BASE, 0.0, TIMEOUT)
    # its timeout passed, but nothing was heard since it was due: no verdict, no wake-up
    assert pmtu.poll(5.0, 0.1) is None
    assert pmtu.next_event(5.0, 0.1) == float('inf')
    assert pmtu.counters['probes_lost'] == 0
    # the peer speaks again: now it counts
    assert pmtu.next_event(5.0, 5.0) == TIMEOUT
    assert pmtu.poll(5.0, 5.0) == BASE
    assert pmtu.counters['probes_lost'] == 1


def test_acknowledgements_that_are_not_ours_change_nothing():
    pmtu = _enabled()
    pmtu.poll(0.0, 0.0)
    probe_id = pmtu.sent(BASE, 0.0, TIMEOUT)
    assert not pmtu.acked(probe_id + 1, BASE, 0.01)   # unknown id
    assert not pmtu.acked(probe_id, BASE + 1, 0.01)   # another size than sent
    assert pmtu.state is State.BASE
    assert pmtu.acked(probe_id, BASE, 0.02)
    assert not pmtu.acked(probe_id, BASE, 0.03)       # the same acknowledgement again
    assert pmtu.state is State.SEARCHING
    assert pmtu.counters['acks_ignored'] == 3


def test_emsgsize_fails_a_probe_at_once_and_the_search_settles_below_the_local_mtu():
    pmtu = _enabled()
    path = Path(1472, local_mtu=1400)
    path.run(pmtu)
    assert pmtu.size == 1400 and pmtu.state is State.SEARCH_COMPLETE
    # a refused size is tried once, not MAX_PROBES times
    assert all(path.probed.count(s) == 1 for s in path.probed if s > 1400)
    assert pmtu.counters['too_big'] >= 1 and pmtu.counters['probes_lost'] == 0


def test_emsgsize_of_the_size_in_use_falls_back_at_once_and_searches_below_it():
    pmtu = _enabled()
    path = Path(1472)
    path.run(pmtu)
    assert pmtu.size == MAX
    pmtu.too_big(MAX, path.now)  # a DATA datagram: the local MTU shrank
    assert pmtu.state is State.BASE and pmtu.size == BASE
    assert pmtu.counters['black_holes'] == 1
    path.mtu = 1300
    path.run(pmtu)
    assert pmtu.size == 1300 and pmtu.state is State.SEARCH_COMPLETE
    assert MAX not in path.probed[path.probed.index(BASE, 1):]  # not tried again


def test_emsgsize_at_the_base_is_an_error():
    pmtu = _enabled()
    pmtu.too_big(BASE, 0.0)
    assert pmtu.state is State.ERROR and pmtu.size == BASE
    assert pmtu.counters['base_too_big'] == 1


def test_black_hole_losses_then_lost_confirmations_fall_back_and_reconverge():
    pmtu = _enabled()
    path = Path(1372)
    path.run(pmtu)
    assert pmtu.size == 1372
    # the path shrinks to 1252: full-size DATA datagrams are lost, none acknowledged
    path.mtu = 1252
    for _ in range(BLACK_HOLE_LOSSES - 1):
        pmtu.data_lost(1372)
    assert not pmtu.confirming
    pmtu.data_lost(1372)
    assert pmtu.confirming and pmtu.size == 1372
    # confirmation probes of the size in use are lost: black hole
    path.run(pmtu)
    assert pmtu.counters['black_holes'] == 1
    assert pmtu.size == 1252 and pmtu.state is State.SEARCH_COMPLETE
    confirm = path.probed.index(1372, path.probed.index(1372) + 1)
    assert path.probed[confirm:confirm + MAX_PROBES] == [1372] * MAX_PROBES
    assert path.probed[confirm + MAX_PROBES] == BASE  # back to the base first


def test_a_full_size_datagram_acknowledged_clears_the_suspicion():
    pmtu = _enabled()
    path = Path(1472)
    path.run(pmtu)
    for _ in range(BLACK_HOLE_LOSSES - 1):
        pmtu.data_lost(MAX)
    pmtu.data_delivered(MAX)  # random loss, not a black hole
    for _ in range(BLACK_HOLE_LOSSES - 1):
        pmtu.data_lost(MAX)
    assert not pmtu.confirming
    pmtu.data_lost(MAX)
    assert pmtu.confirming
    pmtu.data_delivered(MAX)  # data of the full size crossed: confirmed
    assert not pmtu.confirming and pmtu.size == MAX
    # small datagrams say nothing either way
    for _ in range(3 * BLACK_HOLE_LOSSES):
        pmtu.data_lost(BASE)
    assert not pmtu.confirming


def test_a_confirmation_probe_acknowledged_keeps_the_size():
    pmtu = _enabled()
    path = Path(1472)
    path.run(pmtu)
    for _ in range(BLACK_HOLE_LOSSES):
        pmtu.data_lost(MAX)
    path.run(pmtu)  # the path still carries MAX: one probe confirms it
    assert not pmtu.confirming and pmtu.size == MAX
    assert pmtu.counters['confirmed'] == 1 and pmtu.counters['black_holes'] == 0


def test_a_completed_search_searches_again_after_the_raise_timer():
    pmtu = _enabled(raise_s=600.0)
    path = Path(1300)
    path.run(pmtu)
    assert pmtu.size == 1300
    path.mtu = 1472
    assert pmtu.poll(path.now + 1.0, path.now + 1.0) is None
    path.now += 600.0
    path.run(pmtu)
    assert pmtu.size == MAX and pmtu.counters['searches_raised'] == 1
