"""A real swarm for a test: ``arph up`` as its own OS process on a free loopback port (``arph.bench.launcher``)."""

from __future__ import annotations

import os

import pytest

from arph.bench.launcher import LocalSwarm


class Swarm(LocalSwarm):
    """``arph up ARGS``, started at once; with ``endpoint``, the swarm joins (``--connect``) and is asked there.
    ARPH_TEST_LOG=1 shows the swarm's log."""

    def __init__(self, *args: str, endpoint: str | None = None):
        super().__init__(*args, endpoint=endpoint, log=bool(os.environ.get("ARPH_TEST_LOG")), timeout=30)
        self.start()


@pytest.fixture
def swarm_factory():
    made: list[Swarm] = []

    def make(*args: str) -> Swarm:
        s = Swarm(*args)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
