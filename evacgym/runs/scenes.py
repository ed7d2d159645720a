"""Scene specs: one text syntax for a scene of any registered family (:mod:`evacgym.sfm.families`).

A scene spec is ``FAMILY[:VALUE...][:NAME=VALUE...]``, parts separated by ``:``:

* ``none``, ``none:5``, ``one-door:4:6``, ``two-door:4:8``: positional values are the family's
  parameters in schema order (``d`` then ``w`` for the paper's vestibules, in agent diameters);
* ``obstacle:distance=1.5:radius=0.3``: values by name, in any order, after the positional ones
  (``obstacle:1.5:radius=0.3`` is the same scene).

Parameters not given take the family's defaults. Named values are separated by ``:`` and not by
``,`` so that a spec needs no quoting in a CSV cell or in a comma-separated list of scenes
(``--layouts none,obstacle:radius=0.3``). Every value is checked against its parameter's range
(:meth:`~evacgym.sfm.families.Param.check`); bad specs are one-line ``ValueError``\\ s naming the spec
and the parameter. :func:`format_scene_spec` writes the canonical text: positional when the given
parameters are a prefix of the schema (so the old spellings come back unchanged), by name otherwise.
"""

from __future__ import annotations

from typing import Mapping

__all__ = ["parse_scene_spec", "format_scene_spec", "scene_values", "split_design", "SPEC_SYNTAX"]

#: The syntax, for help texts and error messages.
SPEC_SYNTAX = "FAMILY[:VALUE...][:NAME=VALUE...]"


def _family(name: str, text: str):
    from ..sfm.families import family_names, get_family

    try:
        return get_family(name)
    except ValueError:
        raise ValueError(f"scene {text!r}: unknown scene family {name!r}; registered: {', '.join(family_names())}"
                         ) from None


def _number(text: str, pname: str, raw: str) -> float:
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"scene {text!r}: {pname} must be a number, got {raw!r}") from None


def parse_scene_spec(text: str) -> tuple[str, dict[str, float]]:
    """``"one-door:4:6"`` → ``("one-door", {"d": 4.0, "w": 6.0})``; ``"obstacle:radius=0.3"`` →
    ``("obstacle", {"radius": 0.3})``: the family's name and the values the spec gives (schema order,
    each checked against its range; the others are the family's defaults, see :func:`scene_values`).

    Raises a one-line ``ValueError`` for an empty spec, an unknown family or parameter, a value that
    is not a number or out of range, a parameter given twice, a positional value after a named one
    and more positional values than the family has parameters."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"a scene must be a non-empty string {SPEC_SYNTAX} such as 'one-door:4:6', got {text!r}")
    text = text.strip()
    name, *parts = (p.strip() for p in text.split(":"))
    fam = _family(name, text)
    names = fam.param_names
    given: dict[str, float] = {}
    positional = 0
    for part in parts:
        if "=" in part:
            key, _, raw = (x.strip() for x in part.partition("="))
            if key not in names:
                raise ValueError(f"scene {text!r}: family {name!r} has no parameter {key!r}; its parameters are "
                                 f"{', '.join(names) or '(it has none)'}")
        else:
            if len(given) > positional:
                raise ValueError(f"scene {text!r}: positional value {part!r} after a named one; give values in "
                                 f"schema order ({', '.join(names)}) first, then NAME=VALUE")
            if positional >= len(names):
                raise ValueError(f"scene {text!r}: family {name!r} takes at most {len(names)} value(s) "
                                 f"({', '.join(names) or '(it has none)'}), got {len(parts)}")
            key, raw = names[positional], part
            positional += 1
        if key in given:
            raise ValueError(f"scene {text!r}: parameter {key} given twice")
        try:
            given[key] = fam.param(key).check(_number(text, key, raw))
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("scene ") else f"scene {text!r}: {msg}") from None
    return fam.name, {n: given[n] for n in names if n in given}


def format_scene_spec(family: str, values: Mapping[str, float] | None = None) -> str:
    """The canonical spec of ``family`` with ``values`` (``None`` values are left out): positional
    (``one-door:4:6``, ``none``) when the given parameters are the schema's first ones, else every
    value by name in schema order (``obstacle:distance=1.5:radius=0.3``). Values are written with
    ``%g``; ``parse_scene_spec(format_scene_spec(f, v)) == (f, v)`` for values ``%g`` writes exactly."""
    fam = _family(str(family), str(family))
    given = {k: v for k, v in dict(values or {}).items() if v is not None}
    for k in given:
        fam.param(k)  # ValueError naming the family's parameters
    order = [n for n in fam.param_names if n in given]
    if order == list(fam.param_names[:len(order)]):
        parts = [f"{float(given[n]):g}" for n in order]
    else:
        parts = [f"{n}={float(given[n]):g}" for n in order]
    return ":".join([fam.name, *parts])


def scene_values(text: str) -> tuple[str, dict[str, float]]:
    """``(family, values)`` of a spec with every parameter filled in (the family's defaults for those
    it does not give), in schema order: what the scene's layout is built from."""
    name, given = parse_scene_spec(text)
    from ..sfm.families import get_family

    return name, get_family(name).values(given)


def split_design(values: Mapping[str, float]) -> tuple[float | None, float | None, tuple[tuple[str, float], ...]]:
    """``(d, w, design)`` of a family's values, as :class:`~evacgym.sfm.simulate.Scenario` and
    :class:`~evacgym.runs.sweep.Task` take them: ``d``, ``w`` where given (else ``None``) and the
    other parameters as sorted ``(name, value)`` pairs (empty for the paper's families)."""
    d = values.get("d")
    w = values.get("w")
    rest = tuple(sorted((str(k), float(v)) for k, v in values.items() if k not in ("d", "w") and v is not None))
    return (None if d is None else float(d)), (None if w is None else float(w)), rest
