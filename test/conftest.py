# Copyright 2026 pgmpc_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Shared pytest fixtures and options.

* ``--regen-golden`` (or env ``PGMPC_REGEN_GOLDEN=1``): rewrite the golden bags under
  ``test/golden/`` instead of comparing with them (fixture ``regen_golden``).
* ``ros_isolated``: DDS discovery OFF for an in-process test (all its nodes in one Context).
* ``ros_context``: an initialised rclpy ``Context`` of its own, shut down afterwards
  (isolated as ``ros_isolated``).
* ``ros_domain``: a unique ``ROS_DOMAIN_ID`` with localhost-only discovery for tests with
  several OS processes; yields the environment to start them with.
"""

import itertools
import os

import pytest

_DOMAINS = itertools.count()


def pytest_addoption(parser):
    """Add ``--regen-golden``."""
    parser.addoption('--regen-golden', action='store_true', default=False,
                     help='rewrite the golden bags under test/golden/ instead of comparing')


def pytest_configure(config):
    """Register the markers of this test suite."""
    config.addinivalue_line('markers', 'linter: a linter run as a test')
    config.addinivalue_line('markers', 'slow: takes tens of seconds (colcon build, processes)')


@pytest.fixture
def regen_golden(request) -> bool:
    """Return True when the golden files are to be regenerated (explicit flag only)."""
    return bool(request.config.getoption('--regen-golden')
                or os.environ.get('PGMPC_REGEN_GOLDEN', '') == '1')


@pytest.fixture
def ros_isolated(monkeypatch):
    """Turn DDS discovery OFF: only nodes of one Context in this process meet."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)


@pytest.fixture
def ros_context(ros_isolated):
    """Yield an initialised rclpy Context of this test's own; shut it down afterwards."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def unique_domain_id() -> int:
    """Return a ROS domain id in 1..101 unlikely to be used by another test process now."""
    return (os.getpid() * 13 + next(_DOMAINS)) % 101 + 1


@pytest.fixture
def ros_domain(monkeypatch):
    """
    Give this test a unique ``ROS_DOMAIN_ID`` and localhost-only discovery.

    Yields
    ------
    dict
        A copy of ``os.environ`` with the settings, for ``subprocess`` calls; the test's
        own process environment is set alike (for in-process client nodes).

    """
    domain = unique_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    monkeypatch.setenv('PYTHONUNBUFFERED', '1')
    yield dict(os.environ)
