"""``chance.uniform`` for one (seed, agent, episode, tick) in Python ints: the same splitmix64, the same number, in a
process without numpy (a planar arm's model agent, ``agents/scalar.py``)."""

from __future__ import annotations

_MASK = 0xFFFFFFFFFFFFFFFF
_GOLDEN, _M1, _M2 = 0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9, 0x94D049BB133111EB


def _mix(x: int) -> int:
    x = (x + _GOLDEN) & _MASK
    x = ((x ^ (x >> 30)) * _M1) & _MASK
    x = ((x ^ (x >> 27)) * _M2) & _MASK
    return x ^ (x >> 31)


def uniform(seed: int, agent: int, episode: int, tick: int, draw: int = 0) -> float:
    """A uniform number in [0, 1): ``chance.uniform``'s for these counters, bit for bit."""
    h = _mix((seed & _MASK) ^ ((agent * 0x1000193 + draw * 0x51ED27) & _MASK))
    h = _mix(h ^ (episode & _MASK))
    h = _mix(h ^ ((tick << 20) & _MASK))
    return float(h >> 11) * (1.0 / (1 << 53))
