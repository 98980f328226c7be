"""The robots and scenarios that ship with adaptrack, found the same way in every installation.

The repository keeps them at its top level (``robots/``, ``scenarios/``); a wheel or a
``pip install .`` carries copies inside the package (``adaptrack/_bundled/``, made by the
build hook in ``setup.py``); an editable install or a source checkout on ``PYTHONPATH`` reads
the repository's folders directly. :func:`bundled_dir` hides the difference.

On top of that: :func:`bundled_scenarios` lists them (``adaptrack scenarios``),
:func:`resolve_scenario` lets a bundled name stand for its file (``adaptrack run lesson``), and
:func:`init_scenario` copies one, with the bundled URDF it needs, into a folder for editing
(``adaptrack init lesson``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from adaptrack.errors import AdaptrackError, ModelError, ScenarioError

#: URDFs bundled with the package, by name (file ``robots/<name>.urdf``), with a description.
BUNDLED_ROBOTS = {
    "lesson_link": "The lesson's single rotary link (J=2.5, b=0.8, h=5.0)",
    "two_link_planar": "Planar two-link arm in a vertical plane",
    "slotine_li_two_link": "Slotine & Li's two-link example (horizontal plane, the book's parameters)",
}

#: The tool frame of each bundled robot (a bare URDF copied by ``adaptrack init`` lacks the default).
BUNDLED_END_EFFECTOR = {"lesson_link": "link", "two_link_planar": "tool", "slotine_li_two_link": "tool"}

__all__ = [
    "BundledScenario",
    "bundled_dir",
    "bundled_scenarios",
    "init_scenario",
    "resolve_scenario",
]

_PACKAGE = Path(__file__).resolve().parent
_SOURCE_TREE = _PACKAGE.parents[1]  # src/adaptrack -> the repository root

Kind = Literal["robots", "scenarios"]


def bundled_dir(kind: Kind) -> Path:
    """Folder of the bundled URDFs (``"robots"``) or scenario files (``"scenarios"``).

    ``$ADAPTRACK_ROBOTS`` overrides the robots folder. Otherwise the copy inside an installed
    package wins, then the source tree's top-level folder.

    Raises:
        ModelError: If neither exists (a broken installation), naming both places looked at.
    """
    if kind == "robots" and os.environ.get("ADAPTRACK_ROBOTS"):
        return Path(os.environ["ADAPTRACK_ROBOTS"]).resolve()
    installed = _PACKAGE / "_bundled" / kind
    if installed.is_dir():
        return installed
    source = _SOURCE_TREE / kind
    if source.is_dir():
        return source
    raise ModelError(f"the bundled {kind} folder is missing (looked in {installed} and {source}); reinstall adaptrack")


@dataclass(frozen=True)
class BundledScenario:
    """One bundled scenario or sweep file.

    Attributes:
        name: What ``adaptrack run NAME`` (or ``sweep NAME``) accepts: the file stem.
        kind: ``"scenario"`` or ``"sweep"`` (the files under ``scenarios/sweeps/``).
        path: Absolute path of the file.
        robot: ``robot.name`` or ``robot.urdf`` of the scenario (of the base, for a sweep).
        description: The file's ``description`` field.
    """

    name: str
    kind: Literal["scenario", "sweep"]
    path: Path
    robot: str
    description: str


def _read_yaml(path: Path) -> dict:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    yaml = YAML(typ="safe", pure=True)
    yaml.version = (1, 2)
    try:
        data = yaml.load(path.read_text(encoding="utf-8"))
    except (OSError, YAMLError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read it ({exc})") from exc
    return data if isinstance(data, dict) else {}


def _robot_of(data: dict) -> str:
    robot = data.get("robot")
    if isinstance(robot, dict):
        return str(robot.get("name") or robot.get("urdf") or "?")
    return "?"


def bundled_scenarios() -> tuple[BundledScenario, ...]:
    """The bundled scenarios (``scenarios/*.yaml``) then sweeps (``scenarios/sweeps/*.yaml``)."""
    root = bundled_dir("scenarios")
    entries = []
    for path in sorted(root.glob("*.yaml")):
        data = _read_yaml(path)
        entries.append(BundledScenario(path.stem, "scenario", path, _robot_of(data), str(data.get("description", ""))))
    for path in sorted((root / "sweeps").glob("*.yaml")):
        data = _read_yaml(path)
        base = data.get("base")
        robot = _robot_of(_read_yaml((path.parent / base).resolve())) if isinstance(base, str) else "?"
        entries.append(BundledScenario(path.stem, "sweep", path, robot, str(data.get("description", ""))))
    return tuple(entries)


def _names(kind: str) -> list[str]:
    return [entry.name for entry in bundled_scenarios() if entry.kind == kind]


def resolve_scenario(argument: str | os.PathLike, kind: Literal["scenario", "sweep"] = "scenario") -> Path:
    """The file that a command-line ``SCENARIO`` argument means.

    An existing file is itself; a bare name (no folder, no ``.yaml``) that is not a file is
    looked up among the bundled scenarios (or sweeps) of that kind. Anything else is returned
    unchanged, so that reading it reports the missing file.

    Args:
        argument: A path or a bundled name such as ``"lesson"``.
        kind: Which bundled files a bare name may refer to.

    Raises:
        ScenarioError: A bare name that is neither a file nor a bundled name; the message lists
            the bundled names.
    """
    path = Path(argument)
    text = str(argument)
    if path.exists() or "/" in text or os.sep in text or path.suffix in (".yaml", ".yml"):
        return path
    root = bundled_dir("scenarios")  # by file name: parsing every bundled file would cost ~0.3 s
    candidate = (root if kind == "scenario" else root / "sweeps") / f"{text}.yaml"
    if candidate.is_file():
        return candidate
    raise ScenarioError(
        f"{text}: no such file, and no bundled {kind} of that name "
        f"(bundled: {', '.join(_names(kind))}; `adaptrack scenarios` lists them)"
    )


def init_scenario(name: str, folder: str | os.PathLike = ".") -> list[Path]:
    """Copy a bundled scenario, and the bundled URDF it uses, into ``folder`` for editing.

    The scenario becomes ``folder/my_<name>.yaml`` and its ``name:`` line ``name: my_<name>``,
    so the copy's run writes ``out/my_<name>/``, not the bundled run's ``out/<name>/``. When it
    runs a bundled robot (``robot.name: lesson_link``), the URDF is copied to ``folder/robots/``
    and the copy's ``robot.name`` line becomes ``robot.urdf: robots/<robot>.urdf`` (with the
    bundled robot's tool frame as ``end_effector``), so edits to the URDF take effect; every
    other byte of the file is kept. Arms of example-robot-data stay referenced by name (that
    package is installed with adaptrack). A sweep is copied (``my_<sweep>.yaml``) with its base
    scenario beside it (``my_<base>.yaml``, the copy's ``base:`` line rewritten to match).

    Args:
        name: A bundled scenario or sweep name (``adaptrack scenarios``).
        folder: Destination folder, created if missing.

    Returns:
        The files written.

    Raises:
        ScenarioError: Unknown name (the bundled names are listed), a file that exists already
            at a destination (a dangling symbolic link included), a destination that is a file
            or not writable, a folder of the plan that is a file or a symbolic link; nothing is
            written then, and a failure while writing removes what was written (one
            transaction, like a run's folder).
    """
    entry = next((e for e in bundled_scenarios() if e.name == name), None)
    if entry is None:
        raise ScenarioError(
            f"{name}: no bundled scenario or sweep of that name (bundled: "
            f"{', '.join(e.name for e in bundled_scenarios())})"
        )
    folder = Path(folder)
    plan: list[tuple[Path, bytes]] = []  # everything is decided before anything is written
    scenario_path, scenario_dest = entry.path, folder / f"{COPY_PREFIX}{entry.path.name}"
    if entry.kind == "sweep":  # the base goes beside the sweep, and the copy's `base:` says so
        base = _read_yaml(entry.path).get("base")
        if not isinstance(base, str):
            raise ScenarioError(f"{entry.path}: field 'base' must name the base scenario")
        scenario_path = (entry.path.parent / base).resolve()
        scenario_dest = folder / f"{COPY_PREFIX}{scenario_path.name}"
        text = _renamed(entry.path, _rewrite_key_line(entry.path, ("base",), base, scenario_dest.name))
        plan.append((folder / f"{COPY_PREFIX}{entry.path.name}", text.encode("utf-8")))
    plan.extend(_scenario_copy(scenario_path, scenario_dest))
    return _write_all_or_nothing(folder, plan)


def _init_error(path: Path, message: str, hint: str = "") -> ScenarioError:
    return ScenarioError(f"init: {path}: {message}; nothing was written{hint}")


def _check_destination(folder: Path, plan: list[tuple[Path, bytes]]) -> list[Path]:
    """Every check of ``init``'s destination before anything is written; returns the folders to create.

    The destination and every folder of the plan must be a folder (or missing), reached without a
    symbolic link out of the destination; every file of the plan a new path (not even a dangling
    symbolic link: writing through it would create a file outside the destination).
    """
    from adaptrack.io.paths import path_kind, path_length_problem

    missing: list[Path] = []
    probe = folder
    while not os.path.lexists(probe):
        missing.append(probe)
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise _init_error(probe, f"is {path_kind(probe)}, not a folder")
    root = folder.resolve()
    for dest, _ in plan:
        problem = path_length_problem(dest)
        if problem:
            raise _init_error(dest, problem)
        inner = dest.parent
        while inner != folder and inner not in missing:
            if os.path.lexists(inner):
                if inner.is_symlink() or not inner.is_dir():
                    raise _init_error(
                        inner,
                        f"is {path_kind(inner)}, not a folder of the destination "
                        "(init writes only inside the destination)",
                    )
                break
            missing.append(inner)
            inner = inner.parent
        if os.path.lexists(dest):
            kind = path_kind(dest)
            what = "exists already" if kind == "a regular file" else f"exists already ({kind})"
            raise _init_error(dest, what, " (choose another folder or remove it)")
        if os.path.lexists(dest.parent) and not dest.parent.resolve().is_relative_to(root):
            raise _init_error(dest.parent, f"leads outside the destination {folder}")
    return sorted(set(missing), key=lambda p: len(p.parts))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _place(staged: Path, dest: Path) -> None:
    """Put ``staged`` at ``dest`` without ever replacing a path there (a hard link, else an exclusive create)."""
    import errno

    try:
        os.link(staged, dest)
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV):
            raise
        fd = os.open(dest, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # a file system without hard links
        with os.fdopen(fd, "wb") as handle:
            handle.write(staged.read_bytes())


def _write_all_or_nothing(folder: Path, plan: list[tuple[Path, bytes]]) -> list[Path]:
    """Write ``plan`` as one transaction: every file, or (on any error or signal) nothing at all.

    The files are written into a staging folder inside the destination (same file system) and
    then hard-linked into place (a link never replaces an existing path, so a file that appears
    meanwhile is not overwritten); on failure the links made, the staging folder and the folders
    created are removed.

    Raises:
        ScenarioError: One line naming the path (exists, not a folder, read-only, no room ...).
    """
    import shutil
    import tempfile

    to_create = _check_destination(folder, plan)
    created: list[Path] = []
    linked: list[Path] = []
    staging: Path | None = None
    try:
        for path in to_create:
            path.mkdir()
            created.append(path)
        staging = Path(tempfile.mkdtemp(prefix=".adaptrack-init-", dir=folder))
        for number, (dest, content) in enumerate(plan):
            staged = staging / str(number)
            staged.write_bytes(content)
            os.chmod(staged, 0o666 & ~_umask())  # as an ordinary write would make it
            _place(staged, dest)
            linked.append(dest)
        return [dest for dest, _ in plan]
    except BaseException as exc:
        for dest in linked:
            dest.unlink(missing_ok=True)
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
            staging = None
        for path in reversed(created):
            try:
                path.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            where = Path(exc.filename) if exc.filename else folder
            if where.name.isdigit() and where.parent.name.startswith(".adaptrack-init-"):
                where = folder
            raise _init_error(where, f"cannot be written ({exc.strerror or exc})") from None
        raise
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


#: What :func:`init_scenario` puts before a copy's file name and its ``name:``.
COPY_PREFIX = "my_"


def _renamed(path: Path, text: str) -> str:
    """``text`` (the file at ``path``, maybe already edited) with its top-level ``name: N`` line as ``name: my_N``."""
    data = _read_yaml(path)
    name = data.get("name")
    if not isinstance(name, str):
        return text
    lines = text.splitlines(keepends=True)
    index = _key_line(path, text, ("name",))
    pattern = re.compile(r"^name(\s*:\s*)([\"']?)" + re.escape(name) + r"\2")
    replaced, count = pattern.subn(f"name: {COPY_PREFIX}{name}", lines[index], count=1)
    if count != 1:
        raise AdaptrackError(f"{path}: could not rewrite its name line for the copy")
    lines[index] = replaced
    return "".join(lines)


def _scenario_copy(path: Path, dest: Path) -> list[tuple[Path, bytes]]:
    """The scenario's bytes (named ``my_<name>``, robot line rewritten for a bundled robot) and its URDF's."""
    data = _read_yaml(path)
    robot = section if isinstance(section := data.get("robot"), dict) else {}
    robot_name = robot.get("name")
    if robot_name not in BUNDLED_ROBOTS:
        return [(dest, _renamed(path, path.read_text(encoding="utf-8")).encode("utf-8"))]
    urdf = f"robots/{robot_name}.urdf"
    text = _renamed(path, _rewrite_key_line(path, ("robot", "name"), robot_name, urdf, new_key="urdf"))
    if "end_effector" not in robot:  # the bundled robot's tool frame, which a bare URDF lacks
        lines = text.splitlines(keepends=True)
        index = _key_line(path, text, ("robot", "urdf"))
        line = lines[index]
        if line.lstrip().startswith("urdf:"):  # block style: one key per line
            indent = line[: len(line) - len(line.lstrip())]
            lines.insert(index + 1, f"{indent}end_effector: {BUNDLED_END_EFFECTOR[robot_name]}\n")
        text = "".join(lines)
    urdf_source = bundled_dir("robots") / f"{robot_name}.urdf"
    return [(dest, text.encode("utf-8")), (dest.parent / urdf, urdf_source.read_bytes())]


def _key_line(path: Path, text: str, keys: tuple[str, ...]) -> int:
    """0-based line of the key at ``keys`` (ruamel's round-trip loader keeps positions)."""
    from ruamel.yaml import YAML

    yaml = YAML(typ="rt")
    yaml.version = (1, 2)
    node = yaml.load(text)
    try:
        for key in keys[:-1]:
            node = node[key]
        return int(node.lc.key(keys[-1])[0])
    except (KeyError, TypeError, AttributeError) as exc:
        raise AdaptrackError(f"{path}: could not locate its {'.'.join(keys)} line") from exc


def _rewrite_key_line(path: Path, keys: tuple[str, ...], old: str, new: str, new_key: str | None = None) -> str:
    """The file's text with ``keys: old`` replaced by ``new_key: new`` on its own line only."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    index = _key_line(path, text, keys)
    pattern = re.compile(r"\b" + re.escape(keys[-1]) + r"(\s*:\s*)([\"']?)" + re.escape(old) + r"\2")
    replaced, count = pattern.subn(f"{new_key or keys[-1]}: {new}", lines[index], count=1)
    if count != 1:
        raise AdaptrackError(f"{path}: could not rewrite its {'.'.join(keys)} line for the copy")
    lines[index] = replaced
    return "".join(lines)
