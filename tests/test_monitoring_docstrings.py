"""The docstring contract of tests/test_docstrings.py, over damperwatch.monitoring."""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from test_docstrings import _modules, _public_api, _undocumented


def test_every_monitoring_module_has_all():
    assert not [m.__name__ for m in _modules("damperwatch.monitoring")
                if not hasattr(m, "__all__")]


def test_monitoring_docstrings_document_every_parameter():
    gaps = {q: m for q, obj in _public_api("damperwatch.monitoring").items()
            if (m := _undocumented(obj))}
    assert not gaps, gaps
