"""How the suite shares the machine when run with ``pytest -n 2`` (pytest-xdist, as `make test`
does): the flights, modules that fly a formation against the wall clock and judge it by the
drones' own clock, run one after another on one worker, in collection order; every other module
runs whole on whichever worker is free. Two flights at once would each get half the cores
they were measured against; each flight passes beside `stress-ng --cpu 2`, a load the other
worker's tests stay under. Without xdist the marks do nothing and the suite runs serially.

The suite's own load must not come first, though: a worker runs every other module at nice
``NICE_BESIDE_FLIGHTS`` (their browsers, servers and swarms inherit it) and the flights at 0,
so where the two compete for a core the flight gets it, as when the suite ran serially. That
does not shield the flights from anything else on the machine. Lowering a nice value back to
0 needs root (CI runs as root); elsewhere a worker that has run other modules first keeps its
nice for the flights too, which is where both workers are anyway. A clean clone's run with
both workers at nice 0 once failed the relay's module flight (default_8, 80 s at 2x: 14 %
more relay rounds than its drone time, a "stalled" reading after converging) beside a
browser test and a third process, where beside `stress-ng --cpu 2` it had passed."""

import os

import pytest

NICE_BESIDE_FLIGHTS = 5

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


@pytest.hookimpl(tryfirst=True)  # before the module's fixtures are set up
def pytest_runtest_setup(item: pytest.Item) -> None:
    """Under xdist: this worker's nice for the module about to run (module docstring)."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        return
    want = 0 if item.nodeid.split("::", 1)[0] in FLIGHTS else NICE_BESIDE_FLIGHTS
    if os.getpriority(os.PRIO_PROCESS, 0) != want:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, want)
        except PermissionError:
            pass  # not root: a nice value cannot be lowered again
