"""The Ray backend on clusters of several nodes on this machine, with faults (issue 30).

- ray.cluster_utils.Cluster, as Ray's own tests do: a head (no CPUs, so it only schedules) and two
  one-CPU worker nodes, each with a custom resource naming it; the storage is a folder every node
  sees. Runs land on both workers; the node training the DGMRL run is killed after its last.pt; Ray
  retries the task on the other node, which resumes from last.pt to the uninterrupted run's log;
  a run whose worker dies on every try ends FAILED with Ray's reason while the others finish.
- `ray start` as users run it: a head and a worker node as subprocesses, then `campaign run
  --address` and `campaign status` as commands; while the runs train, `campaign status` reads
  them as running and a second `campaign run` leaves them alone. The test stops the nodes itself.

Ray swaps 127.0.0.1 for the machine's own address wherever it finds one, so these tests run in a
private network namespace that has loopback alone (root only; skipped elsewhere, with the reason).
Tokens: Ray's token authentication is on by default; the tests keep their token in tmp_path.
"""
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

import pytest
from helpers import FAULTS
from helpers.campaign import KILL_AT, RAY_START_S, alive, tiny_campaign, wait_for
from helpers.netns import loopback_only
from helpers.training import log_without_wall_time

from dgmrl_sumo.campaign.runner import run_campaign
from dgmrl_sumo.campaign.spec import load_campaign
from dgmrl_sumo.campaign.status import campaign_status
from dgmrl_sumo.campaign.worker import read_state
from dgmrl_sumo.core.runlock import holder

pytestmark = [pytest.mark.slow, pytest.mark.ray_cluster, pytest.mark.xdist_group("ray_cluster")]
ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e . installs it)")
Cluster = pytest.importorskip("ray.cluster_utils").Cluster  # as Ray's own tests make clusters

RAY = str(Path(sys.executable).with_name("ray"))
CAMPAIGN_S = 900  # the longest a tiny campaign may take on a busy 2-core machine


def remove_tree(folder: Path) -> None:
    """rmtree of a Ray temp folder, whose last processes may still be writing there."""
    wait_for(lambda: shutil.rmtree(folder, ignore_errors=True) or not folder.exists(), 30)


def trace(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def events(path: Path, event: str, run_part: str) -> list[dict]:
    return [e for e in trace(path) if e["event"] == event and run_part in e["run"]]


def fault_env(monkeypatch, tmp_path: Path, gate_match: str, die_match: str | None = None) -> tuple[Path, Path]:
    """Environment of every node and driver: the fault hooks, this test's caches and Ray token.
    (trace file, gate file); the gate is closed (the file exists) until the test removes it."""
    trace_file, gate = tmp_path / "trace.jsonl", tmp_path / "gate"
    gate.touch()
    token = tmp_path / "ray_token"
    token.write_text(secrets.token_hex(32))
    for key, value in {"PYTHONPATH": os.pathsep.join(filter(None, [str(FAULTS), os.environ.get("PYTHONPATH")])),
                       "DGMRL_CACHE": str(tmp_path / "cache"), "DGMRL_TEST_TRACE": str(trace_file),
                       "DGMRL_TEST_GATE": str(gate), "DGMRL_TEST_GATE_AT": str(KILL_AT),
                       "DGMRL_TEST_GATE_MATCH": gate_match, "RAY_AUTH_TOKEN_PATH": str(token),
                       "RAY_memory_monitor_refresh_ms": "0",  # only our faults: no OOM kills when busy
                       "RAY_gcs_server_port_wait_time_s": str(RAY_START_S)}.items():  # a busy machine's GCS starts late
        monkeypatch.setenv(key, value)
    if die_match:
        monkeypatch.setenv("DGMRL_TEST_DIE_MATCH", die_match)
    return trace_file, gate


def test_campaign_spreads_over_nodes_and_a_killed_node_loses_nothing(request, tmp_path, monkeypatch, capsys):
    prior, ref = request.getfixturevalue("tiny_prior"), request.getfixturevalue("reference")
    path = tiny_campaign(tmp_path, retries=1, grid=[
        {"methods": ["dgmrl", "ppo"], "scenarios": ["left_turn"], "seeds": [0]},
        {"methods": ["ppo"], "scenarios": ["left_turn"], "seeds": [1]}])
    campaign = load_campaign(path)
    runs = {r.name: r for r in campaign.runs}
    dgmrl = runs["left_turn/dgmrl/seed0"]
    dgmrl.run_dir.mkdir(parents=True)
    shutil.copyfile(prior, dgmrl.run_dir / "prior.pt")
    trace_file, gate = fault_env(monkeypatch, tmp_path, gate_match="/dgmrl/", die_match="/ppo/seed1")
    temp = Path(f"/tmp/ray{os.getpid()}")  # Ray's session files; its socket paths must stay short
    request.addfinalizer(lambda: remove_tree(temp))
    notes = Path("/tmp/ray")  # where Cluster notes the address of the cluster it runs
    if not notes.is_dir():
        notes.mkdir()
        request.addfinalizer(lambda: notes.rmdir() if not any(notes.iterdir()) else None)
    with loopback_only():
        try:
            cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "resources": {"node_head": 1},
                                                                     "temp_dir": str(temp)})
        except Exception as exc:  # noqa: BLE001 - whatever stops Ray here is the reason of the skip
            pytest.skip(f"Ray cannot start here: {exc}")
        try:
            ray.init(address=cluster.address, log_to_driver=False)
            head_id = ray.get_runtime_context().get_node_id()  # the driver's node: never removed
            workers = {name: cluster.add_node(num_cpus=1, resources={name: 1}) for name in ("node_a", "node_b")}
            cluster.wait_for_nodes()
            named = {n["NodeID"]: next(r for r in n["Resources"] if r.startswith("node_")) for n in ray.nodes()}
            assert sorted(named.values()) == ["node_a", "node_b", "node_head"] and named[head_id] == "node_head"
            result = {}
            driver = threading.Thread(target=lambda: result.update(rc=run_campaign(campaign, backend="ray")))
            driver.start()
            assert wait_for(lambda: events(trace_file, "gate", "/dgmrl/"), CAMPAIGN_S), trace(trace_file)
            [stopped] = events(trace_file, "gate", "/dgmrl/")
            doomed = next(n for n in workers.values() if n.node_id == stopped["node"])
            cluster.remove_node(doomed, allow_graceful=False)  # the node dies with the run training on it
            assert wait_for(lambda: not alive(stopped["pid"]), 60), "the first try lives on after its node died"
            gate.unlink()
            driver.join(CAMPAIGN_S)
            assert not driver.is_alive(), "the campaign did not end"
        finally:
            ray.shutdown()
            cluster.shutdown()
    out = capsys.readouterr().out
    assert result["rc"] == 1 and "left_turn/ppo/seed1: FAILED: Ray gave up after 1 retries" in out, out
    states = {s.spec.name: s for s in campaign_status(campaign)}
    assert {name: s.state for name, s in states.items()} == {
        "left_turn/dgmrl/seed0": "done", "left_turn/ppo/seed0": "done", "left_turn/ppo/seed1": "failed"}
    assert "Ray gave up after 1 retries" in states["left_turn/ppo/seed1"].note
    starts = trace(trace_file)
    assert {e["node"] for e in starts if e["event"] == "start"} == set(named) - {head_id}  # both workers trained
    first, retry = events(trace_file, "start", "/dgmrl/")
    assert (first["step"], retry["step"]) == (0, 100) and retry["node"] != first["node"]  # resumed from last.pt
    assert stopped["step"] - retry["step"] <= campaign.runs[0].config["log"]["checkpoint_every"]  # redone, at most
    assert read_state(dgmrl.run_dir).get("resumes") == 1
    ref_runs = {r.name: r for r in ref.runs}
    for name in ("left_turn/dgmrl/seed0", "left_turn/ppo/seed0"):  # exact resume: the uninterrupted rows
        assert log_without_wall_time(runs[name].run_dir / "training_log.csv") == \
            log_without_wall_time(ref_runs[name].run_dir / "training_log.csv"), name


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _session_of(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[3])
    except (OSError, IndexError, ValueError):
        return None


def _stop_sessions(leaders: list[subprocess.Popen]) -> None:
    """SIGTERM each `ray start --block` (it stops its node's processes), then SIGKILL whatever of
    their sessions is left: only the processes these commands started, by pid."""
    for proc in leaders:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    for proc in leaders:
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    sessions = {proc.pid for proc in leaders}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and _session_of(int(entry.name)) in sessions:
            try:
                os.kill(int(entry.name), signal.SIGKILL)
            except ProcessLookupError:
                pass


@contextmanager
def ray_start_cluster(folder: Path):
    """`ray start --head` and `ray start --address` (one CPU each) on loopback; yields the address."""
    port = free_port()
    address = f"127.0.0.1:{port}"
    temp = Path(f"/tmp/ray{port}")  # Ray's socket paths must stay short

    def node(name: str, *args: str) -> tuple[subprocess.Popen, Path]:
        log = folder / f"ray_{name}.log"
        argv = [RAY, "start", "--block", "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
                "--resources", json.dumps({f"node_{name}": 1}), "--object-store-memory", str(80 * 2**20),
                "--disable-usage-stats", "--min-worker-port", "0", "--max-worker-port", "0",
                "--dashboard-agent-listen-port", str(free_port()), "--dashboard-agent-grpc-port", str(free_port()),
                "--metrics-export-port", str(free_port()), "--runtime-env-agent-port", str(free_port()), *args]
        with open(log, "w") as fh:
            return subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True), log

    def started(proc: subprocess.Popen, log: Path) -> None:
        if not wait_for(lambda: proc.poll() is not None or "Ray runtime started" in log.read_text(), 120) \
                or proc.poll() is not None:
            pytest.skip(f"Ray cannot start here: {' '.join(log.read_text().split()[-40:])}")

    nodes: list[subprocess.Popen] = []
    try:
        head = node("head", "--head", "--port", str(port), "--include-dashboard", "false", "--temp-dir", str(temp),
                    "--ray-client-server-port", str(free_port()))
        nodes.append(head[0])
        started(*head)
        worker = node("worker", "--address", address)
        nodes.append(worker[0])
        started(*worker)
        yield address
    finally:
        _stop_sessions(nodes[::-1])
        remove_tree(temp)


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dgmrl_sumo", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_campaign_on_a_cluster_of_ray_start_nodes(tmp_path, monkeypatch):
    path = tiny_campaign(tmp_path, grid=[{"methods": ["ppo"], "scenarios": ["left_turn"], "seeds": [0, 1]}])
    storage = tmp_path / "shared"
    campaign = load_campaign(path, storage=storage)
    trace_file, gate = fault_env(monkeypatch, tmp_path, gate_match="/ppo/")
    with loopback_only(), ray_start_cluster(tmp_path) as address:
        run = ["campaign", "run", str(path), "--backend", "ray", "--address", address, "--storage", str(storage)]
        first = subprocess.Popen([sys.executable, "-m", "dgmrl_sumo", *run], stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        try:
            assert wait_for(lambda: len(events(trace_file, "gate", "/ppo/")) == 2, CAMPAIGN_S), trace(trace_file)
            gated = {e["run"]: e for e in events(trace_file, "gate", "/ppo/")}
            assert len({e["node"] for e in gated.values()}) == 2  # one run on each node
            status = cli("campaign", "status", str(path), "--storage", str(storage), timeout=120)
            assert status.returncode == 0, status.stderr
            for spec in campaign.runs:  # read as running; the trainers keep their locks
                assert f"| {spec.name} | running |" in status.stdout, status.stdout
                assert holder(spec.run_dir)["pid"] == gated[str(spec.run_dir)]["pid"]
            again = cli(*run, timeout=300)
            assert again.returncode == 0, again.stdout + again.stderr
            assert again.stdout.count("already running") == 2 and "nothing to do" in again.stdout, again.stdout
            gate.unlink()
            out, _ = first.communicate(timeout=CAMPAIGN_S)
        finally:
            if first.poll() is None:
                first.kill()
                first.wait()
        assert first.returncode == 0, out
        assert all(f"campaign: {spec.name}: done" in out for spec in campaign.runs), out
    final = cli("campaign", "status", str(path), "--storage", str(storage), timeout=120)
    assert final.returncode == 0 and "2 of 2 runs done" in final.stdout, final.stdout
    assert [s.state for s in campaign_status(campaign)] == ["done", "done"]
