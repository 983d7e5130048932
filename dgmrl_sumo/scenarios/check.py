"""The `validate` command: networks, route files and scenario catalogues, one line per bad file."""
from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.scenarios import catalogue, validation
from dgmrl_sumo.scenarios.shifts import load_shifts
from dgmrl_sumo.scenarios.validation import NetInfo
from dgmrl_sumo.scenarios.validation.xml_reader import open_checked, show_path


def _validate_yaml(path: str | os.PathLike) -> None:
    """A scenario catalogue or a shift file (top-level key shifts): cheap file checks first (size,
    binary), then the file's own."""
    open_checked(path, show_path(path))[0].close()
    resolved = Path(path).resolve()  # they take relative paths from the project root
    raw = read_yaml(resolved)
    if isinstance(raw, dict) and "shifts" in raw:
        load_shifts(resolved)
    else:
        catalogue.validate_catalogue_file(resolved)


def _kind(path: str) -> str:
    name = Path(path).name.lower()
    if name.endswith(".net.xml"):
        return "net"
    if name.endswith(".rou.xml"):
        return "routes"
    if name.endswith((".yaml", ".yml")):
        return "yaml"
    return "unknown"


def _unknown_kind(path: str) -> None:
    if not str(path):
        raise UserInputError(f"{show_path(path)}: empty file name")
    if not Path(path).exists():
        raise UserInputError(f"{show_path(path)}: no such file")
    raise UserInputError(f"{show_path(path)}: unknown file kind (expected .net.xml, .rou.xml, .yaml or .yml)")


def _one_line(path: str, message: str) -> str:
    text = " ".join(str(message).split())
    text = "".join(c if c.isprintable() else "?" for c in text)
    shown = "".join(c if c.isprintable() else "?" for c in show_path(path))
    if not (text.startswith(shown + ":") or text.startswith(str(path) + ":")):
        text = f"{shown}: {text}"
    return text


def _guarded(path: str, check: Callable[[], object]) -> tuple[object | None, str | None]:
    """Run one check; (result, None) on success, (None, one-line reason) on any failure."""
    try:
        return check(), None
    except UserInputError as exc:
        return None, _one_line(path, str(exc))
    except RecursionError:
        return None, _one_line(path, "structure too deeply nested")
    except MemoryError:
        return None, _one_line(path, "out of memory while reading the file")
    except Exception as exc:  # noqa: BLE001 - never a traceback to the user
        return None, _one_line(path, f"internal error while validating: {type(exc).__name__}: {exc}")


def _nets_for_routes(route: str, nets: list[str]) -> list[str]:
    """The networks to check a route file against: the only one given, else the one whose name
    prefixes the route file's name (left_turn_low.rou.xml -> left_turn.net.xml), else all of them."""
    if len(nets) <= 1:
        return nets
    stem = Path(route).name[: -len(".rou.xml")]
    best = None
    for net in nets:
        net_stem = Path(net).name[: -len(".net.xml")]
        if stem == net_stem or stem.startswith(net_stem + "_"):
            if best is None or len(net_stem) > len(Path(best).name) - len(".net.xml"):
                best = net
    return [best] if best is not None else nets


def _check_paths(paths: Iterable[str | os.PathLike],
                 net: str | os.PathLike | NetInfo | None = None) -> list[tuple[str, str | None]]:
    """(path, None) for each valid file, (path, one-line reason) for each bad one, in input order."""
    paths = [str(p) for p in paths]
    results: dict[int, str | None] = {}
    net_infos: dict[str, NetInfo | None] = {}
    net_errors: dict[str, str] = {}
    if isinstance(net, NetInfo):  # an already validated network
        net_infos[net.path] = net
        net = net.path

    def load_net(net_path: str) -> NetInfo | None:
        if net_path not in net_infos:
            info, err = _guarded(net_path, lambda: validation.validate_net(net_path))
            net_infos[net_path] = info  # type: ignore[assignment]
            if err:
                net_errors[net_path] = err
        return net_infos[net_path]

    kinds = [_kind(p) for p in paths]
    given_nets = [p for p, k in zip(paths, kinds) if k == "net"]
    for i, (p, k) in enumerate(zip(paths, kinds)):
        if k == "net":
            load_net(p)
            results[i] = net_errors.get(p)
        elif k == "yaml":
            results[i] = _guarded(p, lambda p=p: _validate_yaml(p))[1]
        elif k == "unknown":
            results[i] = _guarded(p, lambda p=p: _unknown_kind(p))[1]
    for i, (p, k) in enumerate(zip(paths, kinds)):
        if k != "routes":
            continue
        candidates = [str(net)] if net is not None else _nets_for_routes(p, given_nets)
        if not candidates:
            results[i] = _one_line(p, "no network to check against: pass a .net.xml too")
            continue
        first_error = None
        for net_path in candidates:
            info = load_net(net_path)
            if info is None:
                err = _one_line(p, f"cannot check against network {show_path(net_path)}: it is invalid")
            else:
                err = _guarded(p, lambda p=p, info=info: validation.validate_routes(p, info))[1]
            if err is None:
                break  # valid against one of the candidate networks
            first_error = first_error or err
        else:
            results[i] = first_error
            continue
        results[i] = None
    out = [(p, results[i]) for i, p in enumerate(paths)]
    # a --net that was not itself listed still gets its own error line
    if net is not None and str(net) not in paths and str(net) in net_errors:
        out.append((str(net), net_errors[str(net)]))
    return out


def validate_files(paths: Iterable[str | os.PathLike], net: str | os.PathLike | NetInfo | None = None) -> list[str]:
    """One-line error messages (`FILE: reason`) for the bad files among `paths`; empty when all are valid.

    Route files are checked against `net` (a path or a NetInfo) when given, else against the
    .net.xml among `paths` whose name prefixes theirs (or the only one, or any that fits).
    """
    return [err for _, err in _check_paths(paths, net) if err]


def main_validate(paths: list[str], net: str | None = None) -> int:
    """Print `OK FILE` (stdout) or `FILE: reason` (stderr) per file; 0 when all valid, else 2."""
    try:
        if not paths:
            print("validate: no files given", file=sys.stderr)
            return 2
        bad = False
        for path, err in _check_paths(paths, net):
            if err:
                bad = True
                print(err, file=sys.stderr)
            else:
                print(f"OK {show_path(path)}")
        return 2 if bad else 0
    except Exception as exc:  # noqa: BLE001 - last line of defence: never a traceback
        print(f"validate: internal error: {type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


def main(args) -> int:
    """`validate FILE... [--net NET]`."""
    return main_validate(args.files, net=args.net)
