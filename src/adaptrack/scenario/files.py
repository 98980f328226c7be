"""Scenario files: a strict, documented YAML schema and its validation.

A scenario says which robot, which payloads and when, which controller with which gains and
parameterization, which trajectory, how long and how finely to simulate, what to write, and
which baselines to compare. The schema is defined with pydantic models (unknown keys are
rejected with a "did you mean"); YAML is read with ruamel.yaml as YAML 1.2, so ``1e-3`` is a
number (PyYAML's YAML 1.1 reads it as a string). Field-by-field reference: ``docs/scenarios.md``.

Validation happens in two passes, both before anything runs or is written:

1. :func:`load_scenario` checks the file's structure, types and ranges;
2. :func:`adaptrack.scenario.runner.prepare` resolves names against the robot (frames, joints,
   parameters), checks shapes against its DOF, and checks the gains against the step.

Every message names the file, the dotted field path and, where known, the line.
"""

from __future__ import annotations

import difflib
import hashlib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails
from ruamel.yaml.error import YAMLError

from adaptrack.errors import ScenarioError
from adaptrack.scenario.bounded_yaml import load_text, read_file
from adaptrack.scenario.schema import (
    Scenario,
)

__all__ = [
    "Scenario",
    "ScenarioFile",
    "apply_overrides",
    "field_error",
    "load_scenario",
]


class ScenarioFile:
    """A loaded, structurally valid scenario with the bookkeeping needed for messages.

    Attributes:
        path: Absolute path of the file.
        scenario: The validated :class:`Scenario`.
        raw: The plain data (after ``--set`` overrides).
        sha256: Hash of the file's bytes plus the overrides.
    """

    def __init__(self, path: Path, scenario: Scenario, raw: dict, sha256: str, lines: dict):
        self.path = path
        self.scenario = scenario
        self.raw = raw
        self.sha256 = sha256
        self._lines = lines

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths resolve against."""
        return self.path.parent

    @property
    def name(self) -> str:
        """Scenario name (``name`` field, else the file stem)."""
        return self.scenario.name or self.path.stem

    def error(self, field: str, message: str) -> ScenarioError:
        """A :class:`ScenarioError` naming this file, ``field`` and its line when known."""
        return field_error(self.path, field, message, self._lines)


def field_error(path: Path, field: str, message: str, lines: dict | None = None) -> ScenarioError:
    """Format ``<file>:<line>: <field>: <message>`` as a :class:`ScenarioError`."""
    line = _line_of(lines or {}, field)
    where = f"{path}:{line}" if line else f"{path}"
    return ScenarioError(f"{where}: {field}: {message}")


def _line_of(lines: dict, field: str) -> int | None:
    parts = field.split(".")
    while parts:
        key = ".".join(parts)
        if key in lines:
            return lines[key]
        parts.pop()
    return None


def plain_data(node: Any, prefix: str, lines: dict) -> Any:
    """ruamel round-trip nodes -> plain Python, recording the line of every dotted path."""
    if hasattr(node, "items"):
        out = {}
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            try:
                lines[path] = node.lc.key(key)[0] + 1
            except (AttributeError, KeyError, TypeError):
                pass
            out[str(key) if not isinstance(key, str) else key] = plain_data(value, path, lines)
        return out
    if isinstance(node, list):
        out_list = []
        for i, value in enumerate(node):
            path = f"{prefix}.{i}"
            try:
                lines[path] = node.lc.item(i)[0] + 1  # type: ignore[attr-defined]  # ruamel's CommentedSeq
            except (AttributeError, KeyError, TypeError, IndexError):
                pass
            out_list.append(plain_data(value, path, lines))
        return out_list
    if isinstance(node, bool) or node is None:
        return node
    if isinstance(node, int):
        return int(node)
    if isinstance(node, float):
        return float(node)
    if isinstance(node, str):
        return str(node)
    return node


def apply_overrides(raw: dict, overrides: list[str], path: Path) -> dict:
    """Apply ``--set key.sub=value`` overrides (values parsed as YAML) to the plain data."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"{path}: --set '{item}': expected key=value (e.g. simulation.dt=5e-4)")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ScenarioError(f"{path}: --set '{item}': empty key")
        try:
            value = load_text(text, f"{path}: --set {key.strip()}", typ="safe") if text.strip() else None
        except YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ScenarioError(f"{path}: --set {key}: value {text!r} is not valid YAML ({problem})") from exc
        node: Any = raw
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(
                        f"{path}: --set {key}: '{where}' is not a valid list index ({len(node)} entries)"
                    )
                node = node[int(part)]
            elif isinstance(node, dict):
                if part not in node and parts[depth + 1].isdigit():
                    raise ScenarioError(
                        f"{path}: --set {key}: '{where}' is not in the scenario, so it has no entry {parts[depth + 1]}"
                    )
                node = node.setdefault(part, {})
            else:
                raise ScenarioError(f"{path}: --set {key}: '{where}' is not a mapping")
        last = parts[-1]
        if isinstance(node, list):
            if not last.isdigit() or int(last) >= len(node):
                raise ScenarioError(f"{path}: --set {key}: '{last}' is not a valid list index ({len(node)} entries)")
            node[int(last)] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(f"{path}: --set {key}: parent is not a mapping")
    return raw


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> ScenarioFile:
    """Read and structurally validate a scenario file.

    Args:
        path: The YAML file.
        overrides: ``key.sub=value`` strings applied before validation.

    Raises:
        ScenarioError: Unreadable file, bad YAML, unknown keys, wrong types or ranges.
    """
    path = Path(path).expanduser().resolve()
    data = read_file(path, "scenario file")
    try:
        document = load_text(data.decode("utf-8"), str(path))
    except (YAMLError, UnicodeDecodeError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{where}: not valid YAML ({problem})") from exc
    if not hasattr(document, "items"):
        raise ScenarioError(f"{path}: the scenario must be a YAML mapping of sections (robot, controller, ...)")
    lines: dict[str, int] = {}
    raw = plain_data(document, "", lines)
    overrides = list(overrides or [])
    raw = apply_overrides(raw, overrides, path)
    digest = hashlib.sha256(data + "\n".join(overrides).encode()).hexdigest()
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise _first_error(path, exc, lines) from None
    return ScenarioFile(path, scenario, raw, digest, lines)


def _first_error(path: Path, exc: ValidationError, lines: dict) -> ScenarioError:
    errors = exc.errors()
    # Prefer the most specific error: pydantic reports one per Union branch.
    error = _pick(errors)
    loc = [str(p) for p in error["loc"] if not _is_union_tag(p)]
    field = ".".join(loc) if loc else "(top level)"
    kind = error["type"]
    if kind == "extra_forbidden":
        names = _allowed_keys(loc)
        close = _did_you_mean(loc[-1], names)
        hint = f"; did you mean '{close}'?" if close else ""
        message = f"unknown key{hint} (allowed: {', '.join(names)})" if names else "unknown key"
    elif kind == "missing":
        message = "required field is missing"
    elif loc and loc[-1] == "model" and kind == "literal_error":  # the words only: say every form
        from adaptrack.scenario.controller_schema import MODEL_FORMS

        message = f"got {error.get('input')!r}; allowed values: {MODEL_FORMS}"
    elif kind == "literal_error":
        expected = error.get("ctx", {}).get("expected", "")
        message = f"got {error.get('input')!r}; allowed values: {expected}"
    elif kind == "model_type":  # pydantic names the schema's class here: say what is expected instead
        message = f"expected a mapping of {_mapping_keys(loc)} (got {error.get('input')!r})"
    else:
        message = error["msg"]
        if message.startswith("Value error, "):
            message = message[len("Value error, ") :]
        if "input" in error and kind not in ("value_error",) and not isinstance(error["input"], dict):
            message += f" (got {error['input']!r})"
    return field_error(path, field, message, lines)


def _mapping_keys(loc: list[str]) -> str:
    """``{key: ..., ...}`` of the section at ``loc`` (its allowed keys), for a "not a mapping" error."""
    names = _allowed_keys(loc + ["?"])
    return "{" + ", ".join(f"{name}: ..." for name in names) + "}" if names else "keys"


def _is_union_tag(part: Any) -> bool:
    text = str(part)
    return (
        text.startswith(("list[", "dict[", "function-", "constrained-", "literal["))
        or text in ("float", "int", "str", "bool", "RelativeGain", "GammaGroups", "ModelSpec", "BaselineSpec")
        or text.startswith("json-or-python")
    )


#: Errors about the value itself (as opposed to "not a number", "not a list" from the branches of
#: a union that were never meant): these name the actual mistake.
_CONSTRAINTS = (
    "greater_than",
    "greater_than_equal",
    "less_than",
    "less_than_equal",
    "too_short",
    "too_long",
    "finite_number",
    "multiple_of",
)


def _pick(errors: list[ErrorDetails]) -> ErrorDetails:
    """The error to report: the most specific one, the deepest among those.

    A misspelt key produces two errors at the same depth, "unknown key" and "required field is
    missing" for the field it was meant to be; the unknown key (with its "did you mean") wins.
    An unknown key without a close match loses to a range error at the same place (the value
    was accepted by another branch of a union, e.g. Γ by parameter name rather than by group).
    """

    def rank(error: ErrorDetails) -> tuple[int, int, int]:
        loc = [str(p) for p in error["loc"] if not _is_union_tag(p)]
        kind = error["type"]
        if kind == "extra_forbidden":
            fine = 5 if _did_you_mean(loc[-1], _allowed_keys(loc)) else 3
        elif kind == "literal_error" and isinstance(error.get("input"), dict):
            fine = 1  # a mapping never meant the word branch of a union (model: {scaled: ...})
        elif kind in ("literal_error", "value_error") or kind in _CONSTRAINTS:
            fine = 4
        elif kind == "missing":
            fine = 2
        else:
            fine = 1
        specific = fine > 1
        return (int(specific), len(loc), fine)

    best = errors[0]
    best_rank = rank(best)
    for error in errors[1:]:
        r = rank(error)
        if r > best_rank:
            best, best_rank = error, r
    return best


def _allowed_keys(loc: list[str]) -> list[str]:
    """Keys allowed in the mapping that holds ``loc[-1]``."""
    parent_model = _model_at(Scenario, loc[:-1])
    return sorted(parent_model.model_fields) if parent_model else []


def _did_you_mean(key: str, names: list[str]) -> str | None:
    """The allowed name closest to ``key``, ignoring case, ``_`` and ``-`` (``Kd`` -> ``K_D``)."""

    def norm(text: str) -> str:
        return text.lower().replace("_", "").replace("-", "")

    for name in names:
        if norm(name) == norm(key):
            return name
    by_norm = {norm(name): name for name in names}
    close = difflib.get_close_matches(norm(key), list(by_norm), n=1)
    if close:
        return by_norm[close[0]]
    close = difflib.get_close_matches(key, names, n=1)
    return close[0] if close else None


def _model_at(model: type[BaseModel], loc: list[str]) -> type[BaseModel] | None:
    current: Any = model
    for part in loc:
        if part.isdigit():
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        field = current.model_fields.get(part)
        if field is None:
            return None
        current = _inner_model(field.annotation)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def _inner_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _inner_model(arg)
        if found is not None:
            return found
    return None
