"""Run loop-design checks with and without slycot (python-control's optional backend).

python-control reaches slycot in two ways: ``from slycot import ...`` inside a
``try`` (``tf`` through ``tb04ad``, frequency responses through ``tb05ad``)
and ``control.exception.slycot_check()`` (the Riccati/Lyapunov solvers).
:func:`no_slycot` blocks both for the duration of a ``with``: ``sys.modules``
entries of ``None`` make every ``import slycot`` raise ImportError, and the
cached ``slycot_installed`` flag is set to False.  The ``slycot_mode`` fixture
runs a test both ways (the slycot way is skipped where slycot is not installed).
"""

import contextlib
import sys

import control.exception as ce
import pytest

MODES = ("slycot", "no slycot")


@contextlib.contextmanager
def no_slycot():
    """python-control's non-slycot code paths, whether slycot is installed or not."""
    saved = {k: v for k, v in sys.modules.items() if k == "slycot" or k.startswith("slycot.")}
    flag = ce.slycot_installed
    try:
        for k in saved:
            sys.modules[k] = None  # type: ignore[assignment]
        sys.modules["slycot"] = None  # type: ignore[assignment]
        ce.slycot_installed = False
        yield
    finally:
        for k in [k for k in sys.modules if k == "slycot" or k.startswith("slycot.")]:
            del sys.modules[k]
        sys.modules.update(saved)
        ce.slycot_installed = flag


def has_slycot() -> bool:
    with contextlib.suppress(ImportError):
        import slycot  # noqa: F401

        return True
    return False


@pytest.fixture(params=MODES)
def slycot_mode(request):
    """The test body runs once with slycot (skipped if not installed), once without."""
    if request.param == "slycot":
        if not has_slycot():
            pytest.skip("slycot is not installed (pip install ehsvctl[slycot])")
        ce.slycot_installed = None  # re-detect
        assert ce.slycot_check()
        yield request.param
    else:
        with no_slycot():
            yield request.param
