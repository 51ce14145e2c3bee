"""ROS 2 parameter files as rclpy applies them, for the physics cores (no middleware).

A node's effective parameters are its declared defaults (the package's own YAML), then every
``--params-file`` in order (in each, the ``/**`` section first, then the node's own ``node``,
``/node`` or ``/**/node`` section), then explicit overrides; a later value wins and a file may
name any subset.  Nested mappings are parameter groups (``magnet: {bow: {u_max_v: 700}}`` is
``magnet.bow.u_max_v``).  A name that the node does not declare is refused in its own section
and ignored in ``/**`` (it may be another node's), as ROS 2 does.  Every refusal names the
file, the node, the parameter, the value and what is allowed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import yaml

#: the ROS 2 wildcard node name: a section for every node
WILDCARD_NODE = "/**"
#: the key of a node section's parameters
PARAMS_KEY = "ros__parameters"
#: the source of a value that no file or override set (the packaged file's)
DEFAULT = "default"
#: the parameter every ROS 2 node declares; the co-simulation's nodes always run on the
#: simulation clock (``/clock``), so a file may set it, to true only
USE_SIM_TIME = "use_sim_time"


class ParamError(ValueError):
    """A parameter value outside its allowed values: ``<name> = <value> <reason>``.

    The file readers turn it into a message naming the file and the node as well
    (:meth:`NodeParams.error`).
    """

    def __init__(self, name: str, value: Any, reason: str) -> None:
        super().__init__(f"{name} = {value!r} {reason}")
        self.name, self.value, self.reason = name, value, reason


def as_files(paths: str | Path | Sequence[str | Path] | None) -> list[str]:
    """``None``, one file or several files as a list of file names."""
    if paths is None:
        return []
    if isinstance(paths, (str, Path)):
        return [str(paths)]
    return [str(p) for p in paths]


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """YAML as ROS 2 reads a parameter file: ``1e9`` and ``1.0e9`` are doubles (YAML 1.1, and
    so PyYAML, wants ``1.0e+9``); a quoted value stays a string.  Parsed by libyaml where
    PyYAML has it (the same documents, ~10x faster: run start-up reads ~20 parameter files).
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def read_yaml(path: str) -> Any:
    """The YAML document of ``path`` as ROS 2 reads it; ValueError naming the file when it
    is missing, unreadable or not YAML.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the file ({exc})") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None


def flatten_params(params: Mapping, prefix: str = "") -> dict[str, Any]:
    """ROS 2 parameter names of a ``ros__parameters`` mapping: a nested mapping is a group,
    ``magnet: {standard: {poles: 6}}`` is the parameter ``magnet.standard.poles``.
    """
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):  # an empty group sets nothing
            out.update(flatten_params(value, name + "."))
        else:
            out[name] = value
    return out


def node_sections(path: str, node: str) -> list[tuple[str, dict[str, Any]]]:
    """The sections of the ROS 2 parameter file ``path`` that apply to ``node``, flattened, in
    the order ROS 2 applies them: ``/**`` (every node) first, then the node's own (``node``,
    ``/node`` or ``/**/node``). Sections of other nodes are not this node's business.

    Raises
    ------
    ValueError
        Naming the file: not found, not YAML, not a mapping of node names, no section for
        ``node`` (the sections found are listed), a section without ``ros__parameters``.
    """
    doc = read_yaml(path)
    expect = f"'{node}: {{{PARAMS_KEY}: {{name: value, ...}}}}' or '{WILDCARD_NODE}: ...'"
    if not isinstance(doc, dict):
        got = "an empty file" if doc is None else f"a {type(doc).__name__}"
        raise ValueError(
            f"{path}: not a ROS 2 parameter file: expected a mapping {expect} at the top "
            f"level, got {got}"
        )
    own = (node, f"/{node}", f"{WILDCARD_NODE}/{node}")
    keys = [k for k in doc if k == WILDCARD_NODE] + [k for k in doc if k in own]
    if not keys:
        raise ValueError(
            f"{path}: no section for node {node}: expected {expect}; the file has the "
            f"section(s) {[str(k) for k in doc]}"
        )
    out = []
    for key in keys:
        sec = doc[key]
        if (
            not isinstance(sec, dict)
            or set(sec) != {PARAMS_KEY}
            or not isinstance(sec[PARAMS_KEY], (dict, type(None)))
        ):
            text = " ".join(repr(sec).split())
            raise ValueError(
                f"{path}: section {key}: expected '{PARAMS_KEY}: {{name: value, ...}}', "
                f"got {text[:120]}"
            )
        out.append((str(key), flatten_params(sec[PARAMS_KEY] or {})))
    return out


@dataclass(frozen=True)
class NodeParams:
    """A node's effective parameters, as ROS 2 resolves them: the packaged defaults, then every
    file in order (in each its ``/**`` section, then the node's), then the overrides; a later
    value wins.

    Attributes
    ----------
    node : str
        Node name.
    values : dict
        Parameter name (dotted for groups) -> value.
    sources : dict
        Parameter name -> the file that set it, an override's label, or ``"default"``.
    defaults : dict
        Parameter name -> the packaged file its default comes from.
    files : tuple of str
        The files read, in order (the packaged ones not included).
    wildcard_unused : dict
        Names of ``/**`` sections the node does not declare -> (file, value): ignored here, as
        ROS 2 does (they may be another node's); a run refuses those no node declares.
    """

    node: str
    values: dict
    sources: dict
    defaults: dict
    files: tuple = ()
    wildcard_unused: dict = field(default_factory=dict)

    def label(self, *names: str) -> str:
        """Where the first of ``names`` that a file or override set came from, else the
        packaged file of the first name.
        """
        for n in names:
            src = self.sources.get(n, DEFAULT)
            if src != DEFAULT:
                return src
        return self.defaults.get(names[0], "default") if names else "default"

    def error(self, exc: ParamError, related: Sequence[str] = ()) -> ValueError:
        """``exc`` as ``<file>: <node>.<name> = <value> <reason>``."""
        return ValueError(f"{self.label(exc.name, *related)}: {self.node}.{exc}")


def _unknown(label: str, node: str, name: str, value: Any, what: str, allowed: list[str]):
    group = [a for a in allowed if a.startswith(name + ".")]
    reason = f"is a group ({name}.*), not a value" if group else f"unknown {what}"
    return ValueError(f"{label}: {node}.{name} = {value!r}: {reason}; allowed: {allowed}")


def layer_params(
    files: str | Path | Sequence[str | Path] | None,
    node: str,
    default_files: Sequence[str | Path],
    names: Sequence[str],
    *,
    default_node: str | None = None,
    prefixes: Sequence[str] = (),
    what: str = "parameter",
    overrides: Mapping[str, Any] | None = None,
    overrides_label: str | Mapping[str, str] = "override",
    skip_none: bool = True,
) -> NodeParams:
    """Resolve ``node``'s parameters from its packaged ``default_files`` (read as node
    ``default_node``, default ``node``), then ``files`` in order, then ``overrides``.

    A name is declared if it is in ``names`` or starts with one of ``prefixes``. An undeclared
    name in a node's own section or in the overrides is refused (ValueError naming the file,
    the node, the name, the value and the allowed names); in a ``/**`` section it is ignored
    and listed in ``wildcard_unused``. ``overrides_label`` names the overrides in messages and
    in ``sources`` (one label, or one per name); ``None`` overrides are skipped if
    ``skip_none``.
    """
    allowed = list(names) + [f"{p}*" for p in prefixes]

    def declared(name: str) -> bool:
        return name in names or any(name.startswith(p) for p in prefixes)

    out = NodeParams(node, {}, {}, {}, tuple(as_files(files)), {})
    for f in default_files:
        _apply_file(out, str(f), default_node or node, declared, allowed, what, default=True)
    for f in out.files:
        _apply_file(out, f, node, declared, allowed, what)
    for name, v in (overrides or {}).items():
        label = (
            overrides_label
            if isinstance(overrides_label, str)
            else overrides_label.get(name, "override")
        )
        if not declared(name):
            raise _unknown(label, node, name, v, what, allowed)
        if v is not None or not skip_none:
            out.values[name], out.sources[name] = v, label
    return out


def _apply_file(
    out: NodeParams,
    path: str,
    section_node: str,
    declared: Callable[[str], bool],
    allowed: list[str],
    what: str,
    default: bool = False,
) -> None:
    """Apply the sections of ``path`` for ``section_node`` to ``out`` (in place)."""
    for key, params in node_sections(path, section_node):
        for name, v in params.items():
            if name == USE_SIM_TIME:
                _check_use_sim_time(path, key, v)
            elif declared(name):
                out.values[name] = v
                out.sources[name] = DEFAULT if default else path
                if default:
                    out.defaults[name] = path
            elif key == WILDCARD_NODE and not default:
                out.wildcard_unused[name] = (path, v)
            else:
                raise _unknown(path, out.node, name, v, what, allowed)


def _check_use_sim_time(path: str, section: str, value: Any) -> None:
    if value is not True:
        raise ValueError(
            f"{path}: {section}.{USE_SIM_TIME} = {value!r}: allowed only true (the nodes of "
            "the co-simulation always run on the simulation clock /clock)"
        )
