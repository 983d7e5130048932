"""What demonstrations record: expert labels on crafted episodes, lane-change labels, episode counts,
labelled (DART / DAgger) recording, and the held-out test traffic."""
import numpy as np
import pytest

from dgmrl_sumo.buffers.demos import LABELLED, concat_datasets, episodes_dataset, load_demos, save_demos
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.drivers.reference import ConstantSpeedDriver
from dgmrl_sumo.envs.driving_env import DrivingEnv, _session, episode_traffic_seed, lane_change_between
from dgmrl_sumo.envs.spec import MAX_SPEED
from dgmrl_sumo.rollout.record import PolicyBehaviour, record_demos, record_labelled, record_pushed
from dgmrl_sumo.scenarios.catalogue import load_catalogue

pytestmark = pytest.mark.slow  # records SUMO episodes (make test-fast leaves it out)

# Two vehicles parked side by side across both lanes of the left turn's approach, 40 m ahead of the
# ego's entry: the expert must brake to a standstill behind them (it cannot pass).
BOTH_LANES_BLOCKED = """<routes>
    <vehicle id="blocker1" depart="0" departLane="1" departPos="150" departSpeed="0">
        <route edges="west_in north_out"/><stop lane="west_in_1" endPos="155" duration="10000"/>
    </vehicle>
    <vehicle id="blocker0" depart="0" departLane="0" departPos="150" departSpeed="0">
        <route edges="west_in north_out"/><stop lane="west_in_0" endPos="155" duration="10000"/>
    </vehicle>
</routes>
"""
# Only the ego's lane blocked: SUMO's driver changes to the free lane to pass.
EGO_LANE_BLOCKED = BOTH_LANES_BLOCKED.split("<vehicle id=\"blocker0\"")[0] + "</routes>\n"


def speed_of(action) -> float:
    return (float(action[0]) + 1.0) * 0.5 * MAX_SPEED


def drive(env, seed=0):
    """One episode: the expert's own speed (sumo mode) or its branched label executed by the agent
    ego. Returns (labels, ego speeds before each step and after the last, ego lane per step)."""
    env.reset(seed=seed)
    labels, speeds, lanes = [], [env.states.speed[0]], [_session().ego_road()[::2]]
    while True:
        label = env.expert_action() if env.ego_driver == "agent" else None
        _, _, terminated, truncated, info = env.step(label if label is not None else np.zeros(2))
        labels.append(label if label is not None else info["expert_action"])
        speeds.append(env.states.speed[0])
        lanes.append(_session().ego_road()[::2])
        if terminated or truncated:
            return np.array(labels), np.array(speeds), lanes


@pytest.mark.parametrize("ego_driver", ["sumo", "agent"])
def test_labels_of_a_braking_and_stopping_episode(tmp_path, ego_driver):
    routes = tmp_path / "blocked.rou.xml"
    routes.write_text(BOTH_LANES_BLOCKED)
    env = DrivingEnv("left_turn", routes=str(routes), ego_driver=ego_driver, max_steps=150)
    labels, speeds, _ = drive(env)
    # the label is the speed the expert drives one step later: the agent ego executing it drives
    # exactly as SUMO's driver does
    np.testing.assert_allclose([speed_of(a) for a in labels], speeds[1:], atol=1e-4)
    braking = np.flatnonzero(np.diff(speeds) < -0.05)
    assert len(braking) > 10  # the episode really brakes
    assert all(speed_of(labels[i]) < speeds[i] for i in braking)  # a braking label asks for less
    assert speeds[-1] < 0.05 and speed_of(labels[-1]) < 0.05  # standing still behind the blockers
    assert (labels[:, 1] == 0).all()  # no lane change happened, none is recorded


def test_lane_change_labels_only_for_real_lane_changes(tmp_path):
    assert lane_change_between(("west_in", 1), ("west_in", 0)) == -1
    assert lane_change_between(("west_in", 0), ("west_in", 1)) == 1
    assert lane_change_between(("west_in", 1), (":C_8", 0)) == 0  # entering the junction
    assert lane_change_between((":C_8", 0), ("north_out", 0)) == 0  # leaving it into a one-lane exit
    assert lane_change_between((":C_8", 0), (":C_8", 1)) == 0
    # the expert passes a vehicle parked in its lane: labels mark exactly the steps that changed lane
    routes = tmp_path / "blocked.rou.xml"
    routes.write_text(EGO_LANE_BLOCKED)
    env = DrivingEnv("left_turn", routes=str(routes), ego_driver="sumo", max_steps=400)
    labels, _, lanes = drive(env)
    real = [lane_change_between(a, b) for a, b in zip(lanes[:-1], lanes[1:])]
    assert any(real)
    np.testing.assert_array_equal(labels[:, 1], real)
    # a whole expert left turn in traffic keeps its lane: no lane-change label at all, although the
    # ego leaves the junction from lane 1 into a one-lane exit
    env = DrivingEnv("left_turn", ego_driver="sumo")
    for seed in range(3):
        labels, _, lanes = drive(env, seed)
        assert lanes[0][1] == 1 and (labels[:, 1] == 0).all()


def test_demo_episodes_is_a_count(tmp_path):
    path = tmp_path / "demos.npz"
    record_demos("roundabout_easy", 3, path, progress=False)
    whole = load_demos(path)
    assert len(whole["episode_starts"]) == 3
    two = load_demos(path, episodes=2)
    assert len(two["episode_starts"]) == 2
    assert len(two["actions"]) == whole["episode_starts"][2]
    np.testing.assert_array_equal(two["bev"], whole["bev"][: len(two["actions"])])
    with pytest.raises(UserInputError, match="holds 3 episodes, 4 were asked for"):
        load_demos(path, episodes=4)
    merged = concat_datasets([two, whole])
    np.testing.assert_array_equal(merged["episode_starts"],
                                  np.concatenate([two["episode_starts"], whole["episode_starts"] + len(two["actions"])]))


def test_labelled_recording_keeps_failures_and_labels_every_state(tmp_path):
    """DAgger data: a bad driver's episodes (constant speed into a busy roundabout), every visited
    state labelled by the expert, failed episodes included."""
    episodes, results = record_labelled("roundabout_hard", PolicyBehaviour(ConstantSpeedDriver()),
                                        list(range(4)), progress=False)
    assert len(episodes) == 4 and [len(e["actions"]) for e in episodes] == [r.length for r in results]
    labels = np.concatenate([e["actions"] for e in episodes])
    assert np.abs(labels).max() <= 1.0
    assert (labels[:, 0] < 1.0).any()  # the expert would have slowed down where the driver did not
    save_demos(tmp_path / "d.npz", episodes, {"kind": "dagger"})
    data = load_demos(tmp_path / "d.npz")
    assert len(data["actions"]) == len(labels) and data["bev"].shape[1:] == (9, 80, 80)


def test_test_split_has_200_distinct_held_out_traffic_seeds():
    rng = np.random.default_rng(0)
    for sc in load_catalogue(check_files=False).values():
        test = {episode_traffic_seed(sc.seed_range("test"), "test", i, rng) for i in range(200)}
        lo, hi = sc.seed_range("train")
        assert len(test) == 200 and not test & set(range(lo, hi)), sc.name
    env = DrivingEnv("roundabout_easy", split="test")
    assert env.reset(seed=7)[1]["traffic_seed"] == env.scenario.seed_range("test")[0] + 7


def test_pushed_expert_recording_labels_only_the_experts_own_steps():
    """DART-style pushes: pushed steps are unlabelled, the expert's own steps keep their exact labels
    (the speed SUMO's driver reached), and the pushes really move the ego off the expert's speed."""
    episodes, results = record_pushed("left_turn", sigma=3.0, seeds=[0, 1, 2], progress=False)
    flags = np.concatenate([e[LABELLED] for e in episodes])
    assert 0.3 < flags.mean() < 0.98  # some steps pushed, most the expert's
    data = episodes_dataset(episodes)
    np.testing.assert_array_equal(data[LABELLED], flags)
    speed_now = data["node_features"][:, -1, 0, 2] * 15.0
    label_speed = (data["actions"][:, 0] + 1) * 5.0
    # a labelled step's label is the speed of the next frame (same episode)
    nxt = np.flatnonzero(flags[:-1] & ~np.isin(np.arange(1, len(flags)), data["episode_starts"]))
    np.testing.assert_allclose(label_speed[nxt], speed_now[nxt + 1], atol=1e-4)
    assert (data["actions"][~flags] == 0).all()
    env = DrivingEnv("left_turn")
    with pytest.raises(RuntimeError, match="push: needs a SUMO-driven episode"):
        env.push(3.0)


def test_stop_pushes_bring_the_ego_to_a_standstill_and_label_the_experts_restart():
    """record_pushed(stop=True): pushes brake the ego to a standstill (unlabelled steps at 0 m/s), and
    the labelled steps after a push show SUMO's driver setting off again."""
    episodes, results = record_pushed("left_turn", sigma=0.0, seeds=[0, 1], progress=False, stop=True)
    data = episodes_dataset(episodes)
    flags = data[LABELLED]
    assert 0.3 < flags.mean() < 0.98
    speed_now = data["node_features"][:, -1, 0, 2] * 15.0
    label_speed = (data["actions"][:, 0] + 1) * 5.0
    assert (speed_now[~flags] < 0.05).any()  # a push reached a standstill
    starts = set(data["episode_starts"].tolist())
    handed_back = [i for i in range(1, len(flags)) if flags[i] and not flags[i - 1] and i not in starts]
    assert handed_back, "no push ended inside an episode"
    after = np.array(handed_back)
    # from a standstill the expert mostly accelerates at once (or waits, where traffic says so)
    assert (label_speed[after] > speed_now[after] + 0.05).mean() >= 0.5
