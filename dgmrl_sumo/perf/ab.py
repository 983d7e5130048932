"""The learner's update timed against the code of a git revision, interleaved in one process.

    python -m dgmrl_sumo.perf.ab --rev HEAD --threads 1 2

The methods of the classes in FILES are read from ``git show REV:FILE`` and, while a variant's
timing window runs, put on the package's classes in place of the working tree's (parameters,
checkpoints and constructors are the same in both). Variants: "ref" (every file that differs from
REV taken from REV), "work" (the working tree) and, when several files differ, "ref+FILE" (only
that file's change), which is each change's own gain. Every variant first runs one update from
the same weights on the same batch; "check" is the largest relative difference of its losses to
ref's. Then each part (the whole update, the online encoder's forward + backward and its graph
and CNN parts, the target encoder's forward under no_grad and under inference_mode) is timed in
rounds, each round one window of ``--calls`` calls per variant in rotating order; reported: the
best window per variant, ref's best over the variant's (the speed-up) and the median of the
rounds' ratios. The update's FLOPs (as `roofline` counts them) give its fraction of an sgemm
measured at each thread count. ``--bench-train-steps N`` adds `bench-train` runs (left_turn,
DGMRL, N steps; ref and work only, ``--bench-train-rounds`` rounds), the whole trainer in this
process. One JSON object per line.
"""
from __future__ import annotations

import argparse
import ast
import contextlib
import importlib
import json
import statistics
import subprocess
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch

from dgmrl_sumo.perf.roofline import _flops, method_agent, sgemm_gflops
from dgmrl_sumo.perf.update import best_seconds, sync_of

ROOT = Path(__file__).resolve().parents[2]
FILES = ("dgmrl_sumo/models/graph.py", "dgmrl_sumo/models/cnn.py", "dgmrl_sumo/agents/sac_kl.py")
LOSSES = ("q_loss", "v_loss", "actor_loss")


def _methods(source: str) -> dict[tuple[str, str], str]:
    """{(class, method): its syntax tree, dumped} for the methods `using` swaps."""
    out = {}
    for cls in ast.parse(source).body:
        if isinstance(cls, ast.ClassDef):
            for fn in cls.body:
                if isinstance(fn, ast.FunctionDef) and not fn.name.startswith("__"):
                    out[cls.name, fn.name] = ast.dump(fn)
    return out


def ref_modules(rev: str, files: tuple[str, ...] = FILES) -> dict[str, types.ModuleType]:
    """{file: the module as REV has it} for the files where REV's methods differ from the working tree's.

    The module is executed under the package module's name (not registered in sys.modules), so its
    classes name the package classes they stand in for."""
    out = {}
    for path in files:
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True)
        if shown.returncode != 0:
            raise SystemExit(f"git show {rev}:{path}: {shown.stderr.strip()}")
        if _methods(shown.stdout) == _methods((ROOT / path).read_text()):
            continue
        module = types.ModuleType(path[:-3].replace("/", "."))
        exec(compile(shown.stdout, f"{rev}:{path}", "exec"), module.__dict__)  # noqa: S102 - the repo's own code
        out[path] = module
    return out


@contextlib.contextmanager
def using(modules: list[types.ModuleType]) -> Iterator[None]:
    """While the block runs, the package's classes use the methods these modules define (dunder
    methods, class and static methods and properties stay the working tree's)."""
    saved = []
    missing = object()
    for ref in modules:
        live = importlib.import_module(ref.__name__)
        for name, ref_cls in vars(ref).items():
            cls = getattr(live, name, None)
            if not isinstance(ref_cls, type) or ref_cls.__module__ != ref.__name__ or not isinstance(cls, type):
                continue
            for attr, fn in vars(ref_cls).items():
                if isinstance(fn, types.FunctionType) and not attr.startswith("__"):
                    saved.append((cls, attr, cls.__dict__.get(attr, missing)))
                    setattr(cls, attr, fn)
    try:
        yield
    finally:
        for cls, attr, old in reversed(saved):
            if old is missing:
                delattr(cls, attr)
            else:
                setattr(cls, attr, old)


def variants(refs: dict[str, types.ModuleType], per_file: bool = True) -> dict[str, list[types.ModuleType]]:
    """{name: the ref modules it runs}: ref, work and, for several changed files, ref+FILE."""
    out = {"ref": list(refs.values()), "work": []}
    if per_file and len(refs) > 1:
        for path in refs:
            out[f"ref+{Path(path).name}"] = [m for p, m in refs.items() if p != path]
    return out


def parts(agent, batch) -> dict[str, Callable[[], Any]]:
    """The timed calls: the whole update and its encoder parts."""
    enc, target = agent.encoder, agent.encoder_target
    obs = {k: batch.obs[k] for k in agent.obs_keys}
    nxt = {k: batch.next_obs[k] for k in agent.obs_keys}

    def backward(fn):
        def run():
            enc.zero_grad(set_to_none=True)
            fn().sum().backward()
        return run

    def under(mode, fn):
        def run():
            with mode():
                fn()
        return run

    out = {"update": lambda: agent.update(batch), "encoder fwd+bwd": backward(lambda: enc(obs))}
    if enc.graph is not None:
        graph_in = (obs["node_features"], obs["adjacency"], obs["node_mask"])
        out["graph fwd+bwd"] = backward(lambda: enc.graph(*graph_in))
    if enc.cnn is not None:
        out["cnn fwd+bwd"] = backward(lambda: enc.cnn(obs["bev"]))
    out["target fwd no_grad"] = under(torch.no_grad, lambda: agent.v_target(target(nxt)))
    out["target fwd inference_mode"] = under(torch.inference_mode, lambda: agent.v_target(target(nxt)))
    return out


def _emit(row: dict) -> None:
    print(json.dumps(row), flush=True)


def ab(rev: str = "HEAD", threads: tuple[int, ...] = (1, 2), rounds: int = 5, calls: int = 10,
       method: str = "dgmrl", batch_size: int = 32, device: str = "cpu", per_file: bool = True,
       compile_graph: bool = False, bench_train_steps: int = 0, bench_train_rounds: int = 3) -> dict[str, Any]:
    """Run the A/B (module docstring); returns the summary row it prints last."""
    refs = ref_modules(rev)
    if not refs:
        raise SystemExit(f"none of {', '.join(FILES)} differs from {rev}: nothing to compare")
    named = variants(refs, per_file)
    dev = torch.device(device)
    sync = sync_of(dev)
    agents, batch = {}, None
    for name, mods in named.items():
        with using(mods):
            agent, b = method_agent(method, dev, batch_size, prior_members=5)
            if compile_graph:
                agent.compile()
        agents[name] = agent
        batch = b if batch is None else batch  # one batch for all (the priors differ, unseeded)
    _emit({"rev": rev, "changed": list(refs), "variants": list(named), "method": method, "device": str(dev),
           "batch_size": batch_size, "compile": compile_graph})

    checks = {}
    for name, agent in agents.items():
        with using(named[name]):
            torch.manual_seed(0)
            checks[name] = agent.update(batch)
    base = checks["ref"]
    check = {n: max(abs(s[k] - base[k]) / max(abs(base[k]), 1e-12) for k in LOSSES) for n, s in checks.items()}
    _emit({"check": check, "ref_losses": {k: base[k] for k in LOSSES}})

    summary: dict[str, Any] = {"summary": True, "rev": rev, "check": check, "threads": {}}
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        peak = sgemm_gflops(device=str(dev))
        calls_of = {}
        for name, agent in agents.items():
            with using(named[name]):
                calls_of[name] = parts(agent, batch)
                flops = _flops(calls_of[name]["update"])
            calls_of[name]["_flops"] = flops
        windows: dict[str, dict[str, list[float]]] = {}
        order = list(agents)
        for r in range(rounds):
            for part in calls_of["ref"]:
                if part == "_flops":
                    continue
                for name in order[r % len(order):] + order[: r % len(order)]:
                    with using(named[name]):
                        s = best_seconds(calls_of[name][part], calls, 1, sync, warmup=1)
                    windows.setdefault(part, {}).setdefault(name, []).append(s)
        table = {}
        for part, by_name in windows.items():
            ref_w = by_name["ref"]
            table[part] = {name: {"best_ms": round(min(w) * 1e3, 2),
                                  "speedup": round(min(ref_w) / min(w), 3),
                                  "median_round_speedup": round(statistics.median(a / b for a, b in zip(ref_w, w)), 3)}
                           for name, w in by_name.items()}
        for name in agents:
            gflop = calls_of[name]["_flops"] / 1e9
            best = min(windows["update"][name])
            table["update"][name].update(gflop=round(gflop, 4),
                                         fraction_of_sgemm=round(gflop / best / peak, 3))
        row = {"threads": n_threads, "sgemm_gflops": peak, "sgemm_gflops_after": sgemm_gflops(device=str(dev)),
               "parts": table}
        _emit(row)
        summary["threads"][n_threads] = row
    if bench_train_steps:
        both = {n: named[n] for n in ("ref", "work")}
        summary["bench_train"] = bench_train_ab(both, threads, bench_train_rounds, bench_train_steps, device)
    _emit(summary)
    return summary


def bench_train_ab(named: dict[str, list[types.ModuleType]], threads: tuple[int, ...], rounds: int, steps: int,
                   device: str) -> dict[str, Any]:
    """`bench-train` (left_turn, DGMRL) per variant, rounds interleaved: env steps/s and updates/s."""
    from dgmrl_sumo.perf.train import bench_train  # deferred: the trainers and the env, which only this A/B needs

    out: dict[str, Any] = {}
    order = list(named)
    for n_threads in threads:
        runs: dict[str, list[dict]] = {}
        for r in range(rounds):
            for name in order[r % len(order):] + order[: r % len(order)]:
                with using(named[name]):
                    res = bench_train("left_turn", "dgmrl", steps=steps, device=device,
                                      overrides={"torch_threads": n_threads})
                runs.setdefault(name, []).append(res)
                _emit({"bench_train": name, "threads": n_threads, "round": r,
                       **{k: res[k] for k in ("env_steps_per_s", "updates_per_s")}})
        best = {n: max(x["env_steps_per_s"] for x in rs) for n, rs in runs.items()}
        out[n_threads] = {n: {"best_env_steps_per_s": best[n], "ratio_to_ref": round(best[n] / best["ref"], 3),
                              "best_updates_per_s": max(x["updates_per_s"] for x in rs)} for n, rs in runs.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rev", default="HEAD", help="git revision of the reference code (default HEAD)")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts, in turn")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds (one window per variant each)")
    p.add_argument("--calls", type=int, default=10, help="calls per timing window")
    p.add_argument("--method", default="dgmrl", help="a sac_kl-family method (its encoder and sac: settings)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--no-per-file", action="store_true", help="only ref and work, no ref+FILE variants")
    p.add_argument("--compile", action="store_true", help="torch.compile the graph encoders (compile: true)")
    p.add_argument("--bench-train-steps", type=int, default=0, help="also bench-train runs of this many steps")
    p.add_argument("--bench-train-rounds", type=int, default=3, help="interleaved bench-train rounds")
    a = p.parse_args(argv)
    ab(a.rev, tuple(a.threads), a.rounds, a.calls, a.method, a.batch_size, a.device, not a.no_per_file,
       a.compile, a.bench_train_steps, a.bench_train_rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
