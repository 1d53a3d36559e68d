"""The public API documents itself: every module has ``__all__``, and every public
function, class and method documents each parameter of its signature in a numpydoc
"Parameters" section (classes: "Parameters" or "Attributes")."""

import importlib
import inspect
import pkgutil

import pytest

#: Subpackages whose public API is checked.
PACKAGES = ["damperwatch.simulators", "damperwatch.datasets", "damperwatch.experiments",
            "damperwatch.detectors", "damperwatch.commands", "damperwatch"]
#: Known gaps in modules another engineer is rewriting this session (kalman: rms.py,
#: kalman.py, shaping.py, hypotheses.py); listed by name so that nothing else slips.
PENDING = {
    "damperwatch.detectors.hypotheses.check_levels",
    "damperwatch.detectors.kalman.KalmanDetector.class_scores",
    "damperwatch.detectors.kalman.KalmanDetector.filter_models",
    "damperwatch.detectors.kalman.KalmanDetector.log_likelihood",
    "damperwatch.detectors.kalman.KalmanDetector.nuisance_estimates",
    "damperwatch.detectors.kalman.KalmanDetector.remaining_fraction",
    "damperwatch.detectors.kalman.solve_riccati",
    "damperwatch.detectors.rms.RMSDetector.class_scores",
    "damperwatch.detectors.rms.RMSDetector.log_likelihood",
    "damperwatch.detectors.rms.RMSDetector.references",
    "damperwatch.detectors.rms.RMSDetector.remaining_fraction",
    "damperwatch.detectors.shaping.ShapingFilter.psd",
    "damperwatch.detectors.shaping.cross_level_constant",
    "damperwatch.detectors.shaping.cross_level_filter",
    "damperwatch.detectors.shaping.pade_delay",
    # records.py: realdata is extending Record this session.
    "damperwatch.records.Record.channel",
    "damperwatch.records.Record.select",
}


def _documented_names(doc: str) -> set[str]:
    """Names in the numpydoc "Parameters" (and, for classes, "Attributes") sections."""
    names: set[str] = set()
    lines = inspect.cleandoc(doc).splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.strip() in ("Parameters", "Attributes") and set(lines[i + 1].strip()) == {"-"}:
            body = lines[i + 2:]
            for k, entry in enumerate(body):
                if k + 1 < len(body) and body[k + 1].strip() and set(body[k + 1].strip()) == {"-"}:
                    break  # ``entry`` is the next section's title
                if entry and not entry.startswith(" "):
                    head = entry.split(" : ")[0]
                    names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _modules(package: str):
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        yield importlib.import_module(f"{package}.{info.name}")


def _public_api(package: str) -> dict:
    seen = {}
    for module in _modules(package):
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and \
                    obj.__module__ == module.__name__:
                seen[f"{module.__name__}.{name}"] = obj
                if inspect.isclass(obj):
                    for attr, member in vars(obj).items():
                        func = member.__func__ if isinstance(member, (classmethod, staticmethod)) \
                            else member
                        if not attr.startswith("_") and inspect.isfunction(func):
                            seen[f"{module.__name__}.{name}.{attr}"] = func
    return seen


def _undocumented(obj) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    wanted = [n for n in signature.parameters if n not in ("self", "cls")]
    if not wanted:
        return [] if doc else ["<no docstring>"]
    documented = _documented_names(doc)
    return [n for n in wanted if n not in documented]


def test_docstring_parser_sees_what_it_should():
    def sample(a, b, c=1, **kwargs):
        """Sample.

        Parameters
        ----------
        a, b : float
            Two.
        **kwargs
            Rest.

        Returns
        -------
        c : float
        """

    assert _documented_names(sample.__doc__) == {"a", "b", "kwargs"}
    assert _undocumented(sample) == ["c"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_has_all(package):
    missing = [m.__name__ for m in _modules(package) if not hasattr(m, "__all__")]
    assert not missing


@pytest.mark.parametrize("package", PACKAGES)
def test_public_api_docstrings_document_every_parameter(package):
    gaps = {q: m for q, obj in _public_api(package).items()
            if q not in PENDING and (m := _undocumented(obj))}
    assert not gaps, "undocumented parameters:\n" + "\n".join(
        f"  {k}: {', '.join(v)}" for k, v in sorted(gaps.items()))
