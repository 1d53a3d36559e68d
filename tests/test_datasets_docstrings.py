"""Every public function, class and method of damperwatch.datasets documents its parameters."""

import importlib
import inspect
import pkgutil

import damperwatch.datasets as datasets


def _documented_names(doc: str) -> set[str]:
    """Names in the numpydoc "Parameters" (and, for classes, "Attributes") sections."""
    names: set[str] = set()
    lines = inspect.cleandoc(doc).splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.strip() in ("Parameters", "Attributes") and set(lines[i + 1].strip()) == {"-"}:
            body = lines[i + 2:]
            for k, entry in enumerate(body):
                if k + 1 < len(body) and body[k + 1].strip() and set(body[k + 1].strip()) == {"-"}:
                    break
                if entry and not entry.startswith(" "):
                    head = entry.split(" : ")[0]
                    names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _public_api():
    seen = {}
    for info in pkgutil.iter_modules(datasets.__path__):
        module = importlib.import_module(f"damperwatch.datasets.{info.name}")
        assert hasattr(module, "__all__"), module.__name__
        for name in module.__all__:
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
    return [n for n in wanted if n not in _documented_names(doc)]


def test_public_api_docstrings_document_every_parameter():
    gaps = {q: m for q, obj in _public_api().items() if (m := _undocumented(obj))}
    assert not gaps, "undocumented parameters:\n" + "\n".join(
        f"  {k}: {', '.join(v)}" for k, v in sorted(gaps.items()))
