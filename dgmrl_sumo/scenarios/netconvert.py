"""Regenerate networks/*.net.xml from their plain XML sources with the pip package's netconvert.

netconvert heads its output with a comment of the time, its options and their absolute paths; it is
left out, so that unchanged sources give the very same bytes on any machine (`make nets` twice: no diff).
"""
from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import NETWORKS_DIR, display
from dgmrl_sumo.scenarios.validation import validate_net
from dgmrl_sumo.sim.session import sumo_binary, sumo_env

GENERATED_HEADER = re.compile(rb"<!-- generated on .*?-->\s*", re.DOTALL)


def strip_generated_header(xml: bytes) -> bytes:
    """netconvert's output without its leading `generated on` comment (time stamp, paths, options)."""
    return GENERATED_HEADER.sub(b"", xml, count=1)


def netconvert(config: Path, output: Path, timeout_s: float = 120.0) -> bool:
    """Run `netconvert -c config` writing `output` atomically (a failed run leaves the old net), without
    netconvert's header; an output that would not change is not written again. Whether it changed."""
    config = Path(config).resolve()
    output = Path(output).resolve()
    tmp = output.with_name(f".{output.name}.tmp")
    cmd = [sumo_binary("netconvert"), "-c", str(config), "--output-file", str(tmp)]
    try:
        proc = subprocess.run(cmd, cwd=config.parent, capture_output=True, text=True, timeout=timeout_s,
                              env=sumo_env())
    except subprocess.TimeoutExpired:
        tmp.unlink(missing_ok=True)
        raise UserInputError(f"{display(config)}: netconvert did not finish in {timeout_s:.0f} s") from None
    if proc.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        errors = [ln.strip() for ln in (proc.stderr + proc.stdout).splitlines() if ln.startswith("Error")]
        reason = errors[0] if errors else f"netconvert failed (exit {proc.returncode})"
        raise UserInputError(f"{display(config)}: {reason}")
    net = strip_generated_header(tmp.read_bytes())
    if output.is_file() and output.read_bytes() == net:
        tmp.unlink()
        return False
    tmp.write_bytes(net)
    os.replace(tmp, output)
    return True


def build_networks(networks_dir: Path = NETWORKS_DIR, names: list[str] | None = None) -> list[Path]:
    """Build every `<name>.netccfg` of the folder into `<name>.net.xml`; returns the nets built."""
    configs = sorted(Path(networks_dir).glob("*.netccfg"))
    if names:
        known = {c.stem for c in configs}
        for n in names:
            if n not in known:
                raise UserInputError(f"nets: no {n}.netccfg in {display(networks_dir)} (have: {', '.join(sorted(known))})")
        configs = [c for c in configs if c.stem in names]
    built = []
    for config in configs:
        out = config.with_suffix(".net.xml")
        netconvert(config, out)
        validate_net(out)
        built.append(out)
    return built


def main_nets(args) -> int:
    before = {p: p.read_bytes() for p in NETWORKS_DIR.glob("*.net.xml")}
    for path in build_networks(names=args.names or None):
        print(f"{'unchanged' if before.get(path) == path.read_bytes() else 'wrote'} {display(path)}")
    return 0
