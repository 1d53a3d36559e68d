"""Vehicle files: a bogie's parameters as TOML, keys the ``BogieParameters`` field names.

A vehicle file describes the user's own bogie in SI units; keys left out keep
Table 1 of the paper::

    # my bogie (SI units)
    m_b = 3100.0          # kg
    J_btheta = 1900.0     # kg m^2
    track_factor = 1.0    # -

:func:`vehicle_template` prints every key with its unit, default and source
(``damperwatch vehicle --template``); :func:`load_vehicle` reads a file back,
rejecting an unknown key, a value that is not a number, a value out of range
or a file that is not TOML with one message naming the file and the key.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.parameters import PARAMETER_INFO, BogieParameters

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["load_vehicle", "parse_vehicle", "vehicle_template", "vehicle_toml"]


def parse_vehicle(text: str, where: str = "vehicle file") -> BogieParameters:
    """Bogie parameters from the text of a vehicle file (TOML).

    Parameters
    ----------
    text : str
        TOML with top-level keys among the ``BogieParameters`` field names [SI].
    where : str
        How messages name the source, e.g. ``"vehicle file 'bogie.toml'"``.

    Raises
    ------
    ParameterError
        Not TOML (with the line), a table instead of a value, an unknown key,
        a value that is not a number, or a value out of range (naming the key).
    """
    try:
        values = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where} is not valid TOML: {exc}") from None
    nested = [k for k, v in values.items() if isinstance(v, Mapping)]
    if nested:
        raise ParameterError(f"{where}: [{nested[0]}] is a table; write the parameters as "
                             "top-level keys, e.g. m_b = 3100.0")
    try:
        return BogieParameters.from_dict(values)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


def load_vehicle(path: str | os.PathLike) -> BogieParameters:
    """Read a vehicle file (TOML, SI units); keys left out keep Table 1.

    Parameters
    ----------
    path : path-like
        The TOML file.

    Returns
    -------
    BogieParameters

    Raises
    ------
    ParameterError
        A missing or unreadable file, or any problem :func:`parse_vehicle` names.
    """
    path = Path(path)
    where = f"vehicle file {str(path)!r}"
    if not path.is_file():
        raise ParameterError(f"{where} does not exist" if not path.exists()
                             else f"{where} is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{where} is not a text (TOML) file") from None
    return parse_vehicle(text, where)


def _format_value(value: float) -> str:
    text = repr(float(value))
    return text if ("." in text or "e" in text or "inf" in text or "nan" in text) \
        else text + ".0"


def vehicle_toml(params: BogieParameters | None = None, comments: bool = True) -> str:
    """A vehicle file holding every parameter of ``params`` (Table 1 by default).

    Parameters
    ----------
    params : BogieParameters, optional
        The bogie to write.
    comments : bool
        Follow each key with its unit, meaning and Table 1 default.

    Returns
    -------
    str
        TOML text that :func:`parse_vehicle` reads back to ``params`` exactly.
    """
    p = params or BogieParameters()
    default = BogieParameters()
    lines = []
    for name, value in p.to_dict().items():
        line = f"{name} = {_format_value(value)}"
        if comments:
            unit, meaning, source = PARAMETER_INFO[name]
            line = (f"{line:<26}# [{unit}] {meaning}; default {getattr(default, name):g}, "
                    f"{source}")
        lines.append(line)
    return "\n".join(lines) + "\n"


def vehicle_template() -> str:
    """The commented vehicle-file template: every key with its unit, default and source.

    Returns
    -------
    str
        Valid TOML (the Table 1 bogie); edit the values of your bogie and delete
        the lines you want to keep at Table 1.
    """
    head = ("# damperwatch vehicle file: the bogie's parameters in SI units (TOML).\n"
            "# Keys are BogieParameters field names; keys left out keep the default (Table 1\n"
            "# of Dumitriu's paper, Minden-Deutz bogie).  Use with --vehicle FILE.toml.\n")
    return head + vehicle_toml(BogieParameters(), comments=True)
