"""One-time migration: stored evaluations keyed by the old scenario digest get the new one.

    .venv/bin/python experiments/scripts/rekey_scenario_digests.py --dry-run   # counts only
    .venv/bin/python experiments/scripts/rekey_scenario_digests.py             # checkpoints/**/eval.json + the store

The scenario digest used to hash the raw bytes of the net and route files, so a no-op `make nets`
(a new netconvert header) made every evaluation stale; it now hashes their content
(evaluation.evaluate.xml_content_digest). An eval.json whose scenario_sha is the old digest of the
scenario's files, as they are now or as git's HEAD holds them (the nets before the header was dropped),
is of the very same scenario: it is re-keyed, its episodes untouched. A store entry (<store>/
<checkpoint>_<scenario>_<digest>_<split>.{csv,json}) is copied under its new name, merged with an
entry already there; the old files stay, for processes still running the older code. Anything else
(another digest: another scenario definition) is left alone. Running it again changes nothing.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
from pathlib import Path

from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.evaluation.evaluate import (
    EVAL_FORMAT,
    EvalKey,
    _file_digest,
    eval_store_dir,
    read_eval_csv,
    read_stored,
    scenario_digest,
    write_stored,
)
from dgmrl_sumo.scenarios.catalogue import scenario_names


def committed_bytes_digest(path: Path) -> str:
    """The old digest of a file as git's HEAD holds it (the file's bytes now if git has none)."""
    try:
        rel = path.resolve().relative_to(PROJECT_ROOT)
        data = subprocess.run(["git", "show", f"HEAD:{rel}"], cwd=PROJECT_ROOT, capture_output=True,
                              check=True).stdout
    except (ValueError, OSError, subprocess.CalledProcessError):
        return _file_digest(path)
    return hashlib.sha256(data).hexdigest()[:16]


def digest_moves(scenarios: list[str] | None = None) -> dict[str, tuple[set[str], str]]:
    """{scenario: (its old digests, its new digest)}."""
    moves = {}
    for name in scenarios or scenario_names():
        old = {scenario_digest(name, _file_digest), scenario_digest(name, committed_bytes_digest)}
        moves[name] = (old, scenario_digest(name))
    return moves


def _meta(path: Path) -> dict | None:
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    keys = {"format", "checkpoint_sha", "scenario", "scenario_sha", "split"}
    return meta if isinstance(meta, dict) and set(meta) == keys and meta["format"] == EVAL_FORMAT else None


def classify(meta: dict | None, moves: dict) -> str:
    """'move', 'current' or 'other' (not ours to change: unreadable, another scenario definition)."""
    if meta is None or meta["scenario"] not in moves:
        return "other"
    old, new = moves[meta["scenario"]]
    if meta["scenario_sha"] == new:
        return "current"
    return "move" if meta["scenario_sha"] in old else "other"


def rekey_export(path: Path, moves: dict, dry_run: bool = False) -> str:
    """Re-key one exported eval.json in place (its eval.csv stays as it is); what was done."""
    meta = _meta(path)
    verdict = classify(meta, moves)
    if verdict == "move" and not dry_run:
        atomic_write_text(path, json.dumps({**meta, "scenario_sha": moves[meta["scenario"]][1]}))
    return verdict


def rekey_store_entry(path: Path, moves: dict, dry_run: bool = False) -> str:
    """Copy one store entry (its .json path) under the new digest, merged with one already there."""
    meta = _meta(path)
    verdict = classify(meta, moves)
    if verdict != "move":
        return verdict
    key = EvalKey(meta["checkpoint_sha"], meta["scenario"], moves[meta["scenario"]][1], meta["split"])
    episodes = {r.seed: r for r in read_eval_csv(path.with_suffix(".csv"))}
    new_csv, new_json = key.store_files(path.parent)
    moved = read_stored(new_csv, new_json, key)
    if episodes.keys() <= moved.keys():
        return "current"  # moved by an earlier run of this script
    if not dry_run:
        write_stored(new_csv, new_json, key, {**episodes, **moved})
    return verdict


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--committed", type=Path, default=CHECKPOINTS_DIR, help="exported runs (their eval.json)")
    parser.add_argument("--store", type=Path, default=None, help="the evaluation store (default: $DGMRL_CACHE/evals)")
    parser.add_argument("--dry-run", action="store_true", help="count only, write nothing")
    args = parser.parse_args()
    moves = digest_moves()
    for name, (old, new) in moves.items():
        print(f"{name}: {', '.join(sorted(old))} -> {new}")
    store = args.store or eval_store_dir()
    for label, files, rekey in (("eval.json", sorted(args.committed.rglob("eval.json")), rekey_export),
                                ("store entries", sorted(store.glob("*.json")) if store.is_dir() else [],
                                 rekey_store_entry)):
        verdicts = [rekey(path, moves, args.dry_run) for path in files]
        counts = {v: verdicts.count(v) for v in ("move", "current", "other")}
        where = display(args.committed) if label == "eval.json" else display(store)
        print(f"{label} in {where}: {len(files)} found, {counts['move']} "
              f"{'to re-key' if args.dry_run else 're-keyed'}, {counts['current']} already current, "
              f"{counts['other']} left alone (another scenario definition or not an evaluation)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
