"""Test-session settings shared by every module.

With pytest-xdist (the README's ``-n auto --dist loadgroup``) the tests of a module that share
a module-scoped fixture (a trained map, a recorded run) are kept on one worker, so that the
fixture is built once; every other test goes to whichever worker is free.
"""

import pytest


def pytest_collection_modifyitems(config, items):
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        if any(d.scope == "module" for defs in info.name2fixturedefs.values() for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
