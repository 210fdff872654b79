"""Project-wide pytest set-up.

Hypothesis' per-example deadline is a timed assertion: on a shared, loaded 2-core machine (or in
the emulated rig guest) a correct example can take longer than 200 ms, so the deadline is off;
speed is measured by `make bench`, not by tests.
"""
import os

from hypothesis import settings

settings.register_profile("allegro", deadline=None, print_blob=True)
settings.load_profile("allegro")

# The rig's fixtures and its fail-loudly-outside-the-rig hook (tests/rig/conftest.py:
# can_interface, lcm_url, socketcan_bus, json_process, can_probe) for every test directory,
# loaded from that file once here rather than by a loader in each directory.
import importlib.util as _importlib_util  # noqa: E402
from pathlib import Path as _Path  # noqa: E402

_spec = _importlib_util.spec_from_file_location("_allegro_rig_fixtures", _Path(__file__).parent / "rig" / "conftest.py")
_rig = _importlib_util.module_from_spec(_spec)
_spec.loader.exec_module(_rig)

can_interface = _rig.can_interface
lcm_url = _rig.lcm_url
socketcan_bus = _rig.socketcan_bus
json_process = _rig.json_process
can_probe = _rig.can_probe
pytest_runtest_setup = _rig.pytest_runtest_setup


# `make test` sets ALLEGRO_FAIL_ON_SKIP=1: there, on the machine the project supports, a skipped
# test means something was not tested (a missing build product, a tool not installed), so the run
# fails and names each skip with its reason instead of passing quietly. Elsewhere skips stay skips.
_skipped: list[str] = []


def pytest_runtest_logreport(report):
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _skipped.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
    if _skipped and os.environ.get("ALLEGRO_FAIL_ON_SKIP") == "1" and exitstatus == 0:
        session.exitstatus = 1
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        if tr is not None:
            tr.write_line(f"ALLEGRO_FAIL_ON_SKIP: {len(_skipped)} test(s) skipped, which make test does not allow:",
                          red=True)
            for line in _skipped:
                tr.write_line(f"  {line}")
