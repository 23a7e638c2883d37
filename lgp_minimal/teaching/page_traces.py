"""A pytest plugin (``-p lgp_minimal.teaching.page_traces``, in pyproject.toml's addopts): every
notebook cell the test run executes through nbval (chapters, exercises, solutions) fails if its
outputs show what belongs to the build rather than the lesson (a printed path, a warning, a
kernel message: :data:`lgp_minimal.teaching.book.TRACE_PATTERNS`), so that no page a reader
gets holds one."""
import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    outputs = getattr(item, "test_outputs", None)          # nbval's cells keep what they printed
    if call.when != "call" or not report.passed or not outputs:
        return
    from .book import traces

    found = traces(outputs)
    if found:
        report.outcome = "failed"
        report.longrepr = (f"{item.nodeid}: the cell's output shows {'; '.join(found)}, which a reader's "
                           "page must not (print names, not paths; fix or silence the warning)")
