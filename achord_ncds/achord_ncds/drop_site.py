"""
Where to drop: the robot's position or a site on its own trail behind it.

By the time the bottleneck SNR is below the drop bound, the best place for a radio is often a
little behind: a junction covers several branches, and a place with a better recorded SNR
still joins the mesh. Candidates are the current position (with the SNR measured now) and the
robot's own breadcrumbs and comms checkpoints (`<robot>/bc/<n>`, `<robot>/cp/<n>`, each with
the bottleneck SNR recorded there) within `backtrack_range_m` of travel behind it, read from a
replica of the IRM. A candidate qualifies when its SNR is at least `site_min_snr_db` (the radio
must still reach the mesh) and its coverage does not overlap a radio that is there (own, the
base's, a teammate's) or a teammate's intent. Junctions first; then the site farthest from
the base along the trail, which on the path the robot drove is the one least far behind it.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import heapq
import math
from typing import Callable, Collection, Iterable

from achord_comms_model.irm import Irm, IrmNode, IrmNodeType

from achord_ncds.deployment_coordination import TeamIntent, TeamRadio

HERE = 'here'
"""Site id of the robot's current position."""

JUNCTION_LABEL = 'junction'
_TRAIL_TYPES = (IrmNodeType.BREADCRUMB, IrmNodeType.COMMS_CHECKPOINT)


@dataclass(frozen=True)
class Site:
    """A candidate drop site."""

    id: str
    x_m: float
    y_m: float
    # Bottleneck SNR to base recorded there (measured now for HERE), in dB; NaN: unknown.
    snr_db: float
    junction: bool = False
    # Travel from the robot's position back to the site along the IRM, in metres.
    behind_m: float = 0.0


class NoSite(enum.Enum):
    """Why no candidate qualified (the first that applies, teammates before own coverage)."""

    TEAMMATE = 'teammate'
    OWN_COVERAGE = 'own_coverage'
    NOTHING = 'nothing'


@dataclass(frozen=True)
class SiteChoice:
    """The chosen site, or why there is none."""

    site: Site | None
    why_not: NoSite | None = None


def choose_site(candidates: Iterable[Site], *, min_snr_db: float,
                own_covered: Callable[[float, float], bool],
                teammate_covered: Callable[[float, float], bool],
                excluded: Collection[str] = ()) -> SiteChoice:
    """Return the best qualifying site: junctions first, then least travel behind."""
    teammate = own = False
    for site in sorted(candidates, key=lambda s: (not s.junction, s.behind_m, s.id)):
        if site.id in excluded or math.isnan(site.snr_db) or site.snr_db < min_snr_db:
            continue
        if own_covered(site.x_m, site.y_m):
            own = True
        elif teammate_covered(site.x_m, site.y_m):
            teammate = True
        else:
            return SiteChoice(site)
    why = NoSite.TEAMMATE if teammate else NoSite.OWN_COVERAGE if own else NoSite.NOTHING
    return SiteChoice(None, why)


def is_own_trail(node: IrmNode, robot_id: str) -> bool:
    """Return whether an IRM node is one of this robot's breadcrumbs or checkpoints."""
    return node.type in _TRAIL_TYPES and node.id.startswith(
        (f'{robot_id}/bc/', f'{robot_id}/cp/'))


def trail_sites(irm: Irm, robot_id: str, x_m: float, y_m: float,
                range_m: float) -> list[Site]:
    """
    Return this robot's trail sites within range_m of travel behind (x, y).

    Travel starts at the own trail node nearest the position (the straight leg counts) and
    follows traversable IRM edges (any robot's: a teammate's crumbs may be the shorter way).
    """
    own = [n for n in irm.nodes() if is_own_trail(n, robot_id)]
    if not own:
        return []
    start = min(own, key=lambda n: math.hypot(n.position[0] - x_m, n.position[1] - y_m))
    leg = math.hypot(start.position[0] - x_m, start.position[1] - y_m)
    if leg > range_m:
        return []
    dist = {start.id: leg}
    heap = [(leg, start.id)]
    sites = []
    while heap:
        d, node_id = heapq.heappop(heap)
        if d > dist[node_id]:
            continue
        node = irm.node(node_id)
        if is_own_trail(node, robot_id):
            sites.append(Site(node.id, node.position[0], node.position[1], node.snr_db,
                              node.label == JUNCTION_LABEL, d))
        for neighbour, cost in irm.neighbours(node_id).items():
            nd = d + cost
            if nd <= range_m and nd < dist.get(neighbour, math.inf):
                dist[neighbour] = nd
                heapq.heappush(heap, (nd, neighbour))
    return sites


@dataclass(frozen=True)
class TeamRecords:
    """What the replica IRM says about radios and intents."""

    intents: tuple[TeamIntent, ...]
    radios: tuple[TeamRadio, ...]
    # This robot's own radios as the IRM knows them (e.g. from before a restart).
    own_radios: tuple[TeamRadio, ...]


def team_records(irm: Irm, robot_id: str) -> TeamRecords:
    """
    Return teammates' live intents and radios, and this robot's radios, from the IRM.

    An intent without a label (the robot id) is passed on with robot '' for the
    coordinator to count and ignore.
    """
    intents = tuple(
        TeamIntent(n.label, n.position[0], n.position[1], n.id)
        for n in irm.nodes(IrmNodeType.RADIO_DEPLOYMENT_INTENT)
        if n.label != robot_id and n.origin != robot_id)
    radios, own = [], []
    for n in irm.nodes(IrmNodeType.DROPPED_RADIO):
        radio = n.label or n.id.removeprefix('radio:')
        mine = n.origin == robot_id or radio.startswith(f'{robot_id}/')
        owner = robot_id if mine else (radio.split('/', 1)[0] if '/' in radio else n.origin)
        (own if mine else radios).append(TeamRadio(radio, owner, n.position[0], n.position[1]))
    return TeamRecords(intents, tuple(radios), tuple(own))
