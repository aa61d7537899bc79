"""Test-session defaults: every test process gets its own ROS domain and localhost-only discovery."""

from __future__ import annotations

import os

# A distinct ROS_DOMAIN_ID per test process (0..101 are valid with the default port mapping);
# child processes started by the tests inherit it.
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import itertools
from collections.abc import Iterator

import pytest

_domains = itertools.count()


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS domain of this test alone (inherited by the processes it starts)."""
    domain = 101 + (os.getpid() * 7 + next(_domains)) % 100  # 101..200: disjoint from the per-process ids
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    yield domain
