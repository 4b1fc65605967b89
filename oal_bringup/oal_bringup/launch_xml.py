"""ROS 2 XML launch files (``*.launch.xml``): the subset the project's files use, evaluated to
command lines. No rclpy and no ``launch`` package (there are no wheels of it here).

Supported, with the meaning ``ros2 launch`` gives them (docs.ros.org, "Migrating launch
files" / "Using XML, YAML and Python for ROS 2 launch files"):

- tags ``launch``, ``arg`` (name, default, description), ``let`` (name, value),
  ``node`` (pkg, exec, name, namespace, output, args, on_exit="shutdown") with ``param`` (name + value, or
  from) and ``remap`` (from, to), ``include`` (file) with ``arg`` (name, value),
  ``group``; ``if`` / ``unless`` on node, include and group;
- substitutions ``$(var NAME)``, ``$(find-pkg-share PKG)``, ``$(env NAME [DEFAULT])``,
  ``$(equals A B)`` and ``$(not-equals A B)`` ("true" / "false": launch's EqualsSubstitution, for
  conditions like ``if="$(not-equals $(var controller) none)"``).

Anything else (a tag, an attribute, a substitution) is refused by name with its file and
line. Variables are scoped as launch scopes them: a group or an include works on a copy,
an included file sees the including file's variables, and an ``arg`` keeps a value given
from outside (command line, include, enclosing file) over its default.
"""

from __future__ import annotations

import os
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import yaml

TAGS = ("launch", "arg", "let", "node", "param", "remap", "include", "group")
SUBSTITUTIONS = ("var", "find-pkg-share", "env", "equals", "not-equals")
OUTPUTS = ("screen", "log", "both")
#: ``on_exit`` values of a node: ``shutdown`` ends the whole launch when the node exits (the only
#: value the XML frontend of launch takes; ROS 1's required="true").
ON_EXIT = ("shutdown",)
_CONDITION = frozenset({"if", "unless"})
_ATTRIBUTES: dict[str, frozenset[str]] = {
    "launch": frozenset(),
    "arg": frozenset({"name", "default", "description"}),
    "include_arg": frozenset({"name", "value"}),
    "let": frozenset({"name", "value"}),
    "node": frozenset({"pkg", "exec", "name", "namespace", "output", "args", "on_exit"}) | _CONDITION,
    "param": frozenset({"name", "value", "from"}),
    "remap": frozenset({"from", "to"}),
    "include": frozenset({"file"}) | _CONDITION,
    "group": _CONDITION,
}
_ACTIONS = frozenset({"arg", "let", "node", "include", "group"})
_CHILDREN: dict[str, frozenset[str]] = {
    "launch": _ACTIONS, "group": _ACTIONS, "node": frozenset({"param", "remap"}),
    "include": frozenset({"arg"}), "arg": frozenset(), "let": frozenset(), "param": frozenset(),
    "remap": frozenset(),
}


class LaunchError(ValueError):
    """A launch file uses something unsupported or is wrong; the message names file and line."""


@dataclass
class _Element:
    tag: str
    attrib: dict[str, str]
    line: int
    children: list[_Element] = field(default_factory=list)


def _read_xml(path: Path) -> _Element:
    """The element tree of a file, with line numbers (expat: the stdlib's own XML parser)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LaunchError(f"cannot read launch file {path}: {exc.strerror}") from None
    parser = expat.ParserCreate()
    stack: list[_Element] = []
    roots: list[_Element] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        el = _Element(tag, dict(attrs), parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    def text(data: str) -> None:
        if data.strip() and stack:
            raise LaunchError(f"{path}:{parser.CurrentLineNumber}: text {data.strip()!r} inside "
                              f"<{stack[-1].tag}> is not supported (use attributes)")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = text
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise LaunchError(f"{path}: not well-formed XML: {exc}") from None
    return roots[0]


# ----------------------------------------------------------------------------- packages

@dataclass(frozen=True)
class PackageIndex:
    """The ament resource index over AMENT_PREFIX_PATH: what `ros2 run` and find-pkg-share use."""

    prefixes: tuple[Path, ...]

    @classmethod
    def from_env(cls, env: Mapping[str, str]) -> PackageIndex:
        return cls(tuple(Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p))

    def prefix(self, pkg: str) -> Path:
        for prefix in self.prefixes:
            if (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file():
                return prefix
        where = os.pathsep.join(map(str, self.prefixes)) or "(AMENT_PREFIX_PATH is empty)"
        raise LaunchError(f"package {pkg!r} not found in {where}; build and source the workspace")

    def share(self, pkg: str) -> Path:
        return self.prefix(pkg) / "share" / pkg

    def executable(self, pkg: str, exe: str) -> Path:
        path = self.prefix(pkg) / "lib" / pkg / exe
        if not (path.is_file() and os.access(path, os.X_OK)):
            have = sorted(p.name for p in (self.prefix(pkg) / "lib" / pkg).glob("*")) \
                if (self.prefix(pkg) / "lib" / pkg).is_dir() else []
            raise LaunchError(f"no executable {exe!r} in package {pkg!r} ({path}); it has: "
                              f"{', '.join(have) or 'none'}")
        return path


# ----------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class NodeLaunch:
    """One process a launch file starts: its name, where it was declared and its command line."""

    name: str
    pkg: str
    exec: str
    cmd: tuple[str, ...]
    output: str
    where: str
    on_exit: str | None = None  # "shutdown": the launch ends when this node exits


@dataclass
class _Scope:
    variables: dict[str, str]


@dataclass
class _Run:
    index: PackageIndex
    env: Mapping[str, str]
    nodes: list[NodeLaunch] = field(default_factory=list)
    declared: set[str] = field(default_factory=set)
    files: list[Path] = field(default_factory=list)


def _matching_paren(text: str, start: int, where: str) -> int:
    depth = 1
    for i in range(start, len(text)):
        if text.startswith("$(", i):
            depth += 1
        elif text[i] == ")":
            depth -= 1
            if depth == 0:
                return i
    raise LaunchError(f"{where}: unbalanced '$(' in {text!r}")


def substitute(text: str, scope: _Scope, run: _Run, where: str) -> str:
    """Text with every $(...) replaced (innermost first)."""
    out, i = [], 0
    while True:
        j = text.find("$(", i)
        if j < 0:
            out.append(text[i:])
            return "".join(out)
        out.append(text[i:j])
        k = _matching_paren(text, j + 2, where)
        out.append(_evaluate(substitute(text[j + 2 : k], scope, run, where), scope, run, where))
        i = k + 1


def _evaluate(inner: str, scope: _Scope, run: _Run, where: str) -> str:
    try:
        words = shlex.split(inner)
    except ValueError as exc:
        raise LaunchError(f"{where}: cannot split $({inner}): {exc}") from None
    if not words:
        raise LaunchError(f"{where}: empty substitution $()")
    kind, args = words[0], words[1:]
    if kind not in SUBSTITUTIONS:
        raise LaunchError(
            f"{where}: substitution $({kind} ...) is not supported by oal launch; "
            f"supported: {', '.join(f'$({s})' for s in SUBSTITUTIONS)}"
        )
    if kind == "var":
        if len(args) != 1:
            raise LaunchError(f"{where}: $(var NAME) takes one name, got {args}")
        if args[0] not in scope.variables:
            known = ", ".join(sorted(scope.variables)) or "none"
            raise LaunchError(f"{where}: launch variable {args[0]!r} is not set (set here: {known})")
        return scope.variables[args[0]]
    if kind == "find-pkg-share":
        if len(args) != 1:
            raise LaunchError(f"{where}: $(find-pkg-share PKG) takes one package name, got {args}")
        try:
            return str(run.index.share(args[0]))
        except LaunchError as exc:
            raise LaunchError(f"{where}: {exc}") from None
    if kind in ("equals", "not-equals"):
        if len(args) != 2:
            raise LaunchError(f"{where}: $({kind} A B) takes two values, got {args}")
        return "true" if (args[0] == args[1]) == (kind == "equals") else "false"
    if not 1 <= len(args) <= 2:
        raise LaunchError(f"{where}: $(env NAME [DEFAULT]) takes a name and an optional default, got {args}")
    if args[0] in run.env:
        return run.env[args[0]]
    if len(args) == 2:
        return args[1]
    raise LaunchError(f"{where}: environment variable {args[0]} is not set and $(env) gives no default")


def _check(el: _Element, path: Path, kind: str | None = None) -> str:
    where = f"{path}:{el.line}"
    if el.tag not in TAGS:
        raise LaunchError(
            f"{where}: <{el.tag}> is not supported by oal launch; supported tags: {', '.join(TAGS)}"
        )
    allowed = _ATTRIBUTES[kind or el.tag]
    extra = sorted(set(el.attrib) - allowed)
    if extra:
        raise LaunchError(
            f"{where}: attribute {', '.join(extra)} of <{el.tag}> is not supported by oal launch; "
            f"supported: {', '.join(sorted(allowed)) or 'none'}"
        )
    for child in el.children:
        if child.tag not in _CHILDREN[el.tag]:
            if child.tag not in TAGS:
                _check(child, path)  # the unsupported-tag message
            raise LaunchError(
                f"{path}:{child.line}: <{child.tag}> is not allowed inside <{el.tag}>; "
                f"allowed: {', '.join(sorted(_CHILDREN[el.tag])) or 'nothing'}"
            )
    return where


def _need(el: _Element, name: str, where: str) -> str:
    if name not in el.attrib:
        raise LaunchError(f"{where}: <{el.tag}> needs the attribute {name!r}")
    return el.attrib[name]


def _truth(text: str, where: str) -> bool:
    value = text.strip().lower()
    if value in ("true", "1"):
        return True
    if value in ("false", "0"):
        return False
    raise LaunchError(f"{where}: a condition must be true, false, 1 or 0, got {text!r}")


def _enabled(el: _Element, scope: _Scope, run: _Run, where: str) -> bool:
    if "if" in el.attrib and not _truth(substitute(el.attrib["if"], scope, run, where), where):
        return False
    return not ("unless" in el.attrib and _truth(substitute(el.attrib["unless"], scope, run, where), where))


def _actions(parent: _Element, scope: _Scope, run: _Run, path: Path) -> None:
    for el in parent.children:
        where = _check(el, path)
        if el.tag == "arg":
            name = _need(el, "name", where)
            run.declared.add(name)
            if name not in scope.variables:
                if "default" not in el.attrib:
                    raise LaunchError(
                        f"{where}: launch argument {name!r} is required (no default): "
                        f"give it as {name}:=VALUE"
                    )
                scope.variables[name] = substitute(el.attrib["default"], scope, run, where)
        elif el.tag == "let":
            scope.variables[_need(el, "name", where)] = substitute(
                _need(el, "value", where), scope, run, where
            )
        elif not _enabled(el, scope, run, where):
            continue
        elif el.tag == "group":
            _actions(el, _Scope(dict(scope.variables)), run, path)
        elif el.tag == "include":
            _include(el, scope, run, path, where)
        else:
            run.nodes.append(_node(el, scope, run, path, where))


def _include(el: _Element, scope: _Scope, run: _Run, path: Path, where: str) -> None:
    inner = _Scope(dict(scope.variables))
    for arg in el.children:
        arg_where = _check(arg, path, "include_arg")
        inner.variables[_need(arg, "name", arg_where)] = substitute(
            _need(arg, "value", arg_where), scope, run, arg_where
        )
    file = Path(substitute(_need(el, "file", where), scope, run, where))
    if file.resolve() in [f.resolve() for f in run.files]:
        raise LaunchError(f"{where}: {file} includes itself (through {' -> '.join(map(str, run.files))})")
    _file(file, inner, run)


def _node(el: _Element, scope: _Scope, run: _Run, path: Path, where: str) -> NodeLaunch:
    def sub(text: str, at: str = where) -> str:
        return substitute(text, scope, run, at)

    pkg, exe = sub(_need(el, "pkg", where)), sub(_need(el, "exec", where))
    try:
        executable = run.index.executable(pkg, exe)
    except LaunchError as exc:
        raise LaunchError(f"{where}: {exc}") from None
    name = sub(el.attrib["name"]) if "name" in el.attrib else None
    namespace = sub(el.attrib["namespace"]) if "namespace" in el.attrib else None
    output = sub(el.attrib.get("output", "log"))
    if output not in OUTPUTS:
        raise LaunchError(f"{where}: output={output!r}; allowed: {', '.join(OUTPUTS)}")
    on_exit = sub(el.attrib["on_exit"]) if "on_exit" in el.attrib else None
    if on_exit is not None and on_exit not in ON_EXIT:
        raise LaunchError(f"{where}: on_exit={on_exit!r}; allowed: {', '.join(ON_EXIT)}")
    try:
        args = shlex.split(sub(el.attrib.get("args", "")))
    except ValueError as exc:
        raise LaunchError(f"{where}: args: {exc}") from None
    ros: list[str] = []
    if name:
        ros += ["-r", f"__node:={name}"]
    if namespace:
        ros += ["-r", f"__ns:=/{namespace.strip('/')}"]
    for child in el.children:
        at = _check(child, path)
        if child.tag == "remap":
            ros += ["-r", f"{sub(_need(child, 'from', at), at)}:={sub(_need(child, 'to', at), at)}"]
        elif "from" in child.attrib:
            if set(child.attrib) != {"from"}:
                raise LaunchError(f"{at}: <param from=...> takes no name or value")
            file = Path(sub(child.attrib["from"], at))
            if not file.is_file():
                raise LaunchError(f"{at}: parameter file {file} does not exist")
            ros += ["--params-file", str(file)]
        else:
            ros += [
                "-p",
                f"{sub(_need(child, 'name', at), at)}:={_typed(sub(_need(child, 'value', at), at))}",
            ]
    label = "/".join(p for p in ((namespace or "").strip("/"), name or exe) if p)
    cmd = (str(executable), *args, *(["--ros-args", *ros] if ros else []))
    return NodeLaunch(label, pkg, exe, cmd, output, where, on_exit)


def _typed(text: str) -> str:
    """A param value as the YAML `-p name:=value` takes, typed as launch types it: by YAML
    (1 -> integer, true -> bool, [1, 2] -> array), strings quoted ('' too: rcl refuses `-p a:=`)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if value is None or isinstance(value, dict):
        value = text
    # a string always quoted: rcl's YAML reads y, n, on, off unquoted as booleans (PyYAML does not)
    style = "'" if isinstance(value, str) else None
    dumped: str = yaml.safe_dump(value, default_flow_style=True, default_style=style, width=float("inf"))
    return dumped.removesuffix("\n...\n").strip()


def _file(path: Path, scope: _Scope, run: _Run) -> None:
    root = _read_xml(path)
    if root.tag != "launch":
        raise LaunchError(f"{path}:{root.line}: the root element must be <launch>, got <{root.tag}>")
    _check(root, path)
    run.files.append(path)
    _actions(root, scope, run, path)
    run.files.pop()


def parse_arguments(items: Sequence[str]) -> dict[str, str]:
    """``name:=value`` command-line launch arguments, by ``ros2 launch``'s rule: no ``:=``, an empty
    name or an empty value (``name:=``) is refused (its message), the last of a name wins. A
    launch file's "none" is therefore a word (``load_port:=none``), never an empty value."""
    out = {}
    for item in items:
        n = item.count(":=")
        if n == 0 or item.startswith(":=") or (n == 1 and item.endswith(":=")):
            raise LaunchError(f"malformed launch argument {item!r}, expected format '<name>:=<value>'")
        name, _, value = item.partition(":=")
        out[name] = value
    return out


def load_launch(path: str | Path, arguments: Mapping[str, str], env: Mapping[str, str]) -> list[NodeLaunch]:
    """The processes a launch file starts, in file order, with ``arguments`` given from outside."""
    run = _Run(PackageIndex.from_env(env), env)
    _file(Path(path), _Scope(dict(arguments)), run)
    unknown = sorted(set(arguments) - run.declared)
    if unknown:
        raise LaunchError(
            f"{path}: unknown launch argument {', '.join(unknown)}; "
            f"declared: {', '.join(sorted(run.declared)) or 'none'}"
        )
    names = [n.name for n in run.nodes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise LaunchError(f"{path}: more than one node named {', '.join(dup)}")
    return run.nodes
