"""How the suite shares the machine when run with ``pytest -n 2`` (pytest-xdist, as `make test`
does): the flights, modules that fly a formation against the wall clock and judge it by the
drones' own clock, run one after another on one worker, in collection order; every other module
runs whole on whichever worker is free. Two flights at once would each get half the cores
they were measured against; each flight passes beside `stress-ng --cpu 2`, a load the other
worker's tests stay under. Without xdist the marks do nothing and the suite runs serially."""

import pytest

FLIGHTS = frozenset({
    "tests/airborne/test_stock_agent.py",
    "tests/gcs/core/test_leave_rejoin.py",
    "tests/gcs/core/test_relay_e2e.py",
    "tests/gcs/server/test_live.py",
    "tests/gcs/test_station_cli.py",
    "tests/gcs/test_stock_clock.py",
    "tests/gcs/test_stock_e2e.py",
    "tests/sim/test_arduplane.py",
    "tests/sim/test_swarm.py",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group by module (a module's fixtures are set up once, on one worker), the flights as
    one group."""
    for item in items:
        module = item.nodeid.split("::", 1)[0]
        item.add_marker(pytest.mark.xdist_group("flights" if module in FLIGHTS else module))
