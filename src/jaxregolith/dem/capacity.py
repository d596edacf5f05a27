"""How long the engine's lists are: a dense packing's pairs per particle, and the ladder of
lengths that grown lists take (few distinct lengths, so few compiles)."""

from __future__ import annotations

import math

from jaxregolith.errors import InputError

__all__ = ["DENSE_PAIRS_PER_PARTICLE", "ladder_capacity"]

#: Half pairs per particle within the list cutoff of a settled random packing (about six
#: contacts, three half pairs, and the neighbours within the skin): the floor of a measured
#: list capacity, per mobile particle.
DENSE_PAIRS_PER_PARTICLE = 4


def ladder_capacity(size: int, growth: float = 1.25, floor: int = 8, per_doubling: int = 2) -> int:
    """A list length with room for ``size`` entries: the smallest rung of the ladder
    round(``floor`` * 2^(k / ``per_doubling``)) holding ``growth`` x ``size`` (at least
    ``floor``): by default the sqrt(2) ladder.

    Lists grown to rungs take few distinct lengths, so a run compiles its step once per rung it
    uses (a settling pour grown to need x 1.25 each time compiled five step programs for 54
    spheres), and runs of similar size share their compiled programs. ``per_doubling = 1``
    (a doubling ladder): fewer rungs, so fewer compiles, for more padding.
    """
    if not (isinstance(per_doubling, int) and per_doubling >= 1):
        raise InputError(f"per_doubling = {per_doubling!r} must be an integer >= 1")
    need = growth * max(int(size), floor)
    k = max(math.ceil(per_doubling * math.log2(need / floor) - 1e-9), 0)
    return int(round(floor * 2.0 ** (k / per_doubling)))
