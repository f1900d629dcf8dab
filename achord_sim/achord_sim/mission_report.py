"""
The mission's report: what each robot did for the team and whether its data arrived.

Every figure comes from what was measured in the run: the world's account (radios that fell,
hops that datagrams actually took, behaviour states seen, dispenser status, checkpoints that
reached the base's IRM) and the base's delivery account. Nothing is taken from the settings.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence


def compose(*, world: Mapping[str, Any], deliveries: Mapping[str, Any],
            robots: Sequence[str], elapsed_s: float, finished: bool) -> dict[str, Any]:
    """Return report.json's content; `ok` only when every reliable message arrived once."""
    world_robots = world.get('robots', {}) if isinstance(world, Mapping) else {}
    streams = deliveries.get('streams', []) if isinstance(deliveries, Mapping) else []
    out: dict[str, Any] = {}
    for robot in robots:
        seen = world_robots.get(robot, {})
        mine = [s for s in streams if s.get('robot') == robot]
        out[robot] = {
            'radios_dropped': int(seen.get('radios_dropped', 0)),
            'jams_retried': int(seen.get('jams', 0)),
            'checkpoints': int(seen.get('checkpoints_at_base', 0)),
            'max_hops': int(seen.get('max_hops_to_base', 0)),
            'skipped_drops_for_teammate': int(seen.get('skipped_for_teammate', 0)),
            'backtracks': int(seen.get('backtracks', 0)),
            'rtc_episodes': [{'reached_waiting': bool(e.get('reached_waiting')),
                              'ended_by': str(e.get('ended_by', ''))}
                             for e in seen.get('rtc_episodes', [])],
            'max_distance_from_base_m': float(seen.get('max_distance_from_base_m', 0.0)),
            'travelled_m': float(seen.get('travelled_m', 0.0)),
            'delivered': sum(int(s.get('delivered', 0)) for s in mine),
            'expected': sum(int(s.get('expected', 0)) for s in mine),
            'duplicates': sum(int(s.get('duplicates', 0)) for s in mine),
            'key_out_of_order': sum(int(s.get('out_of_order', 0)) for s in mine
                                    if s.get('ordered')),
        }
    exact = bool(mine_ok(streams, robots)) and int(deliveries.get('rejected', 0) or 0) == 0 \
        and int(deliveries.get('unexpected', 0) or 0) == 0
    return {'ok': bool(finished and exact), 'elapsed_s': round(elapsed_s, 1),
            'robots': out, 'radios': list(world.get('radios', [])),
            'world_t_s': world.get('t_s')}


def mine_ok(streams: Sequence[Mapping[str, Any]], robots: Sequence[str]) -> bool:
    """Return whether every robot has streams and each arrived complete, once, in order."""
    if not streams:
        return False
    robots_seen = {s.get('robot') for s in streams}
    return set(robots) <= robots_seen and all(s.get('ok') for s in streams)


def table_lines(report: Mapping[str, Any]) -> list[str]:
    """Return the per-robot table printed at the end of a mission."""
    head = (f"{'robot':<7} {'radios':>6} {'jams':>4} {'skips':>5} {'cps':>4} {'hops':>4} "
            f"{'rtc (waited/ended by)':<30} {'delivered':>11} {'dups':>4}")
    lines = [head]
    for robot, r in report['robots'].items():
        episodes = ', '.join(f"{'W' if e['reached_waiting'] else '-'}/{e['ended_by']}"
                             for e in r['rtc_episodes']) or 'none'
        lines.append(f"{robot:<7} {r['radios_dropped']:>6} {r['jams_retried']:>4} "
                     f"{r['skipped_drops_for_teammate']:>5} {r['checkpoints']:>4} "
                     f"{r['max_hops']:>4} {episodes:<30} "
                     f"{r['delivered']:>5}/{r['expected']:<5} {r['duplicates']:>4}")
    return lines
