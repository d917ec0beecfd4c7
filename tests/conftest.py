"""Session set-up shared by every test module.

Under pytest-xdist (the README's command runs ``-n auto``) the controller process has every numba kernel
compiled once before the workers start (:func:`mslms.testbed.warm.compile_kernels_in_two_processes`): the
workers then load numba's cache instead of compiling the same kernels side by side and writing the same cache
entries at once.  A serial run (``-n 0``, or no pytest-xdist) skips it: each kernel compiles when a test first
needs it.
"""

from __future__ import annotations


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has warmed the cache
        return
    if not getattr(config.option, "numprocesses", None) or config.option.collectonly:
        return
    from mslms.testbed.warm import compile_kernels_in_two_processes

    config._mslms_warm_s = compile_kernels_in_two_processes()


def pytest_terminal_summary(terminalreporter, config):
    s = getattr(config, "_mslms_warm_s", None)
    if s is not None:  # outside pytest's own clock: say it, so that the suite's whole time can be read
        terminalreporter.write_line(f"numba kernels compiled or loaded before the workers started: {s:.1f} s")
