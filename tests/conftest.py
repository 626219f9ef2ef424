"""How the suite shares the machine when run on two workers (``make test-parallel``:
``pytest -n 2 --dist loadgroup``, pytest-xdist): the flights, modules that fly a formation
against the wall clock and judge it by the drones' own clock, run one after another on one
worker, in collection order; every other module runs whole on whichever worker is free. 15.5
min on an idle machine against ~27 serially. ``make test`` stays serial: beside
`stress-ng --cpu 2` the other worker's load on top failed relay flights (README,
Limitations), where each flight passes beside that load alone. Without xdist the marks do
nothing."""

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
