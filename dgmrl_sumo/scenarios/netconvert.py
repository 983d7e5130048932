"""Regenerate networks/*.net.xml from their plain XML sources with the pip package's netconvert."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import NETWORKS_DIR, display
from dgmrl_sumo.scenarios.validation import validate_net
from dgmrl_sumo.sim.session import sumo_binary, sumo_env


def netconvert(config: Path, output: Path, timeout_s: float = 120.0) -> None:
    """Run `netconvert -c config` writing `output` atomically (a failed run leaves the old net)."""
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
    os.replace(tmp, output)


def build_networks(networks_dir: Path = NETWORKS_DIR, names: list[str] | None = None) -> list[Path]:
    """Build every `<name>.netccfg` of the folder into `<name>.net.xml`; returns the nets written."""
    configs = sorted(Path(networks_dir).glob("*.netccfg"))
    if names:
        known = {c.stem for c in configs}
        for n in names:
            if n not in known:
                raise UserInputError(f"nets: no {n}.netccfg in {display(networks_dir)} (have: {', '.join(sorted(known))})")
        configs = [c for c in configs if c.stem in names]
    written = []
    for config in configs:
        out = config.with_suffix(".net.xml")
        netconvert(config, out)
        validate_net(out)
        written.append(out)
    return written


def main_nets(args) -> int:
    for path in build_networks(names=args.names or None):
        print(f"wrote {display(path)}")
    return 0
