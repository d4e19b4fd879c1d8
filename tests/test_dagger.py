"""Tests of DAgger (agents.learning.dagger) and the expert labeller on tiny runs: the beta
schedule, the label budget, label aggregation across rounds, resuming after a round,
and seeded rounds (same command, same datasets and policies)."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from agents.common.observations import RANGES_KEY, Observation
from agents.expert.labeller import LABEL_SOURCES, ExpertLabeller, Label, LabelSettings
from agents.expert.policy import ExpertSettings
from agents.learning.collect import EpisodeRecord
from agents.learning.dagger import (
    BetaSchedule,
    DaggerError,
    DaggerSettings,
    RoundResult,
    best_round,
    build_parser,
    dagger,
    main,
    settings_from_args,
)
from agents.learning.labels import (
    LabelStoreError,
    aggregate,
    keep_within_budget,
    load_round,
    moving_replans,
    round_dir,
)
from agents.learning.train_bc import FitSettings
from planner import Plan

ENV = "ParkEnv/PaperReverse-v0"  # the expert plans it in ~0.05 s


def tiny(out: Path, **changes) -> DaggerSettings:
    """Two episodes a round, 12 steps each at most, a 16x16 net fitted for one epoch."""
    base = DaggerSettings(
        env_id=ENV, out=out, observation=Observation("lidar", beams=8), rounds=2, episodes=2,
        seed=7, beta=BetaSchedule(0.5), max_steps=12,
        fit=FitSettings(epochs=1, net_arch=(16, 16), batch_size=32, ego_goal=True, threads=1),
        progress=False)
    return replace(base, **changes)


def test_beta_schedule() -> None:
    half = BetaSchedule(0.5)
    assert [half(i) for i in range(4)] == [1.0, 0.5, 0.25, 0.125]
    assert [BetaSchedule(0.0)(i) for i in range(3)] == [1.0, 0.0, 0.0]
    assert [BetaSchedule(1.0)(i) for i in range(3)] == [1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="beta decay"):
        BetaSchedule(1.5)
    with pytest.raises(ValueError, match="round index"):
        half(-1)


def _record(index: int, steps: int) -> EpisodeRecord:
    return EpisodeRecord(
        index=index, seed=index, observations={"observation": np.zeros((steps + 1, 6))},
        actions=np.full((steps, 2), index, dtype=np.float32), rewards=np.zeros(steps),
        terminations=np.zeros(steps, bool), truncations=np.zeros(steps, bool),
        infos={"crashed": np.zeros(steps + 1, bool)}, outcome={"steps": steps}, wall_s=0.0)


def test_label_budget_keeps_whole_episodes_then_cuts_one() -> None:
    kept = keep_within_budget([_record(0, 5), _record(1, 5), _record(2, 5)], 8)
    assert [r.steps for r in kept] == [5, 3]
    cut = kept[1]
    assert cut.truncations.tolist() == [False, False, True]
    assert cut.observations["observation"].shape == (4, 6)
    assert cut.infos["crashed"].shape == (4,)
    assert cut.outcome == {"steps": 3, "cut_at_budget": True}
    assert keep_within_budget([_record(0, 5)], 0) == []
    driven = replace(_record(0, 5), outcome={"steps": 5, "learner_steps": 5})
    assert keep_within_budget([driven], 2)[0].outcome["learner_steps"] == 2  # not 5 of 2


def test_labeller_tracks_its_plan_and_replans_off_the_tube() -> None:
    env = Observation().make_env(ENV)
    try:
        obs, _ = env.reset(seed=0)
        labeller = ExpertLabeller(env)
        labeller.reset()
        sources = []
        for step in range(12):
            label = labeller.label(obs)
            sources.append(label.source)
            assert label.action.shape == (2,) and np.all(np.abs(label.action) <= 1.0)
            assert label.speed == labeller.expert.adapter.state().speed
            assert step > 0 or label.speed == 0.0  # a plan from rest, then under way
            # drive the labels, but swerve at full lock for four steps
            action = np.array([1.0, -1.0], np.float32) if 3 <= step < 7 else label.action
            obs, _, terminated, truncated, _ = env.step(action)
            assert not (terminated or truncated)
        assert sources[0] == "replanned" and sources[1:3] == ["tracked", "tracked"]
        assert "replanned" in sources[4:]  # the swerve left the tube
        assert set(sources) <= set(LABEL_SOURCES)
    finally:
        env.close()
    with pytest.raises(ValueError, match="inside the expert's replanning thresholds"):
        ExpertLabeller(env, expert_settings=ExpertSettings(replan_error_m=0.1),
                       settings=LabelSettings(tube_m=0.3))


def _label_states(settings: LabelSettings, steps: int, learner_drove, drive
                  ) -> list[tuple[Label, int | None]]:
    """Label ``steps`` states of ``ENV`` (seed 0), each with the held plan's gear after
    labelling; ``learner_drove(step)`` is passed to the labeller and ``drive(step, label,
    speed)`` gives the action executed."""
    env = Observation().make_env(ENV)
    try:
        obs, _ = env.reset(seed=0)
        labeller = ExpertLabeller(env, settings=settings)
        labeller.reset()
        seen = []
        for step in range(steps):
            label = labeller.label(obs, learner_drove=learner_drove(step))
            seen.append((label, labeller.expert.plan_direction))
            obs, *_ = env.step(drive(step, label, labeller.expert.adapter.state().speed))
        return seen
    finally:
        env.close()


def test_labeller_replans_where_the_learner_stopped_the_car() -> None:
    """With a rest speed, the states where the learner's braking left the car at rest on
    the plan (inside the tube) are labelled by new plans; without one, by the held plan."""
    def braking(step: int) -> bool:  # the learner brakes along the plan and holds
        return 4 <= step < 10

    def drive(step: int, label: Label, speed: float) -> np.ndarray:
        action = label.action.copy()
        if braking(step):  # park_env: -1 takes 0.2 m/s off in a step
            action[0] = np.clip(-speed / 0.2, -1.0, 1.0)
        return action

    def sources(settings: LabelSettings) -> list[str]:
        seen = _label_states(settings, 12, lambda step: braking(step) and step > 4, drive)
        return [label.source for label, _ in seen]

    assert sources(LabelSettings())[1:] == ["tracked"] * 11
    stopped = sources(LabelSettings(rest_speed=0.1))
    assert stopped[:7] == ["replanned"] + ["tracked"] * 6  # 0.28 m/s at step 6
    assert stopped[7:10] == ["replanned"] * 3 and stopped[10:] == ["tracked"] * 2
    with pytest.raises(ValueError, match="rest_speed"):
        LabelSettings(rest_speed=-1.0)


def test_labeller_keeps_the_gear_of_a_car_moving_against_its_plan() -> None:
    """The learner drives back along a forward plan: with a keep-gear speed the state is
    labelled by a new plan that begins in reverse once the car reverses faster than it;
    without, by the held plan, which brakes (accelerates forward) until the car leaves the
    tube."""
    def drive(step: int, label: Label, speed: float) -> np.ndarray:
        action = label.action.copy()
        if step >= 3:  # park_env: full reverse takes 0.2 m/s a step
            action[0] = -1.0
        return action

    def run(settings: LabelSettings) -> list[tuple[str, float, int | None, float]]:
        return [(label.source, label.speed, gear, float(label.action[0]))
                for label, gear in _label_states(settings, 10, lambda step: step > 3, drive)]

    held = run(LabelSettings())
    assert held[0][2] == 1  # the plan drives forward first
    assert [s for s, *_ in held[1:]] == ["tracked"] * 9
    assert all(a > 0 for _, v, _, a in held if v < -0.3)  # braking the reversing car
    kept = run(LabelSettings(keep_gear_speed=0.3))
    first = next(i for i, (_, v, _, _) in enumerate(kept) if v < -0.3)
    assert kept[first][0] == "replanned" and kept[first][2] == -1 and kept[first][3] < 0
    assert [s for s, *_ in kept[first + 1:]] == ["tracked"] * (9 - first)
    assert kept[:first] == held[:first]
    with pytest.raises(ValueError, match="keep_gear_speed"):
        LabelSettings(keep_gear_speed=-1.0)


def test_an_expert_that_gave_up_plans_again_only_once_something_changed() -> None:
    """With a planner that never converges, the car held at rest is planned for once,
    not every ``retry_steps`` labels (the same input would fail the same way); once the
    car has moved the expert tries again."""
    env = Observation().make_env(ENV)
    try:
        obs, _ = env.reset(seed=0)
        labeller = ExpertLabeller(env, settings=LabelSettings(retry_steps=2))
        asked = []

        def never(scenario, settings=None):
            asked.append(scenario.start)
            return Plan("local_minimum", "a planner that never converges", scenario.name)

        labeller.expert.planner.plan = never
        labeller.reset()
        sources, calls = [], []
        for step in range(9):
            label = labeller.label(obs)
            sources.append(label.source)
            calls.append(len(asked))
            push = np.array([1.0, 0.0], np.float32) if step == 5 else label.action
            obs, *_ = env.step(push)  # brake-and-hold, but one push forward at step 5
        assert sources == ["no_plan"] * 9
        first = calls[0]
        assert first >= 1  # the first planning and its fallbacks
        assert calls[:6] == [first] * 6  # at rest: no new planning at steps 2 and 4
        assert calls[-1] > first  # moved at step 5: planned again at step 6 or 8
        assert asked[first] != asked[0]  # from where the push left the car
    finally:
        env.close()


@pytest.fixture(scope="module")
def resumed(tmp_path_factory) -> tuple[Path, Path]:
    """One run made as round 0 then resumed for round 1, one made in one go."""
    root = tmp_path_factory.mktemp("dagger")
    a, b = root / "resumed", root / "at_once"
    dagger(tiny(a, rounds=1))
    (root / "round0.mtime").write_text(str((round_dir(a, 0) / "labels-v0").stat().st_mtime_ns))
    dagger(tiny(a, rounds=2))
    dagger(tiny(b, rounds=2))
    return a, b


def test_rounds_write_datasets_and_policies(resumed) -> None:
    out, _ = resumed
    run = json.loads((out / "run.json").read_text())
    assert run["rounds"] == 2 and run["observation"]["name"] == "lidar"
    assert (out / "policy.zip").is_file()
    for i, beta in ((0, 1.0), (1, 0.5)):
        info = json.loads((round_dir(out, i) / "round.json").read_text())
        assert info["status"] == "finished" and info["beta"] == beta
        dataset = load_round(out, i)
        assert dataset.total_episodes == 2 and dataset.total_steps == info["labels"]
        assert RANGES_KEY in dataset.observation_space.spaces
        episode = next(dataset.iterate_episodes())
        acted = episode.infos["learner_acted"]
        assert not acted[0] and (not acted.any() if i == 0 else True)
        assert episode.infos["label_source"][0] == -1
        assert set(episode.infos["label_source"][1:]) <= set(range(len(LABEL_SOURCES)))
    assert json.loads((round_dir(out, 1) / "round.json").read_text())["learner_fraction"] > 0


def test_labels_aggregate_across_rounds(resumed) -> None:
    out, _ = resumed
    observations, labels, _ = aggregate(out, 2)
    per_round = [np.concatenate([e.actions for e in load_round(out, i).iterate_episodes()])
                 for i in range(2)]
    assert np.array_equal(labels, np.concatenate(per_round).astype(np.float32))
    assert observations[RANGES_KEY].shape == (len(labels), 8)
    run = json.loads((out / "run.json").read_text())
    second = json.loads((round_dir(out, 1) / "round.json").read_text())
    assert run["labels"] == second["labels_total"] == second["fit_transitions"] == len(labels)


def test_the_fit_can_leave_out_the_replans_of_moving_cars(resumed) -> None:
    out, _ = resumed
    _, every, _ = aggregate(out, 2)
    _, kept, _ = aggregate(out, 2, drop_replans_above=0.05)
    source, speed = [], []
    for i in range(2):
        for episode in load_round(out, i).iterate_episodes():
            n = len(episode.actions)
            source.append(episode.infos["label_source"][1:n + 1])
            speed.append(episode.infos["label_speed"][1:n + 1])
            assert episode.infos["label_speed"][0] == 0.0  # the reset entry
    source, speed = np.concatenate(source), np.concatenate(speed)
    moving = (source == LABEL_SOURCES.index("replanned")) & (np.abs(speed) > 0.05)
    assert np.any(speed != 0.0) and np.all(np.isfinite(speed))
    assert moving.any() and not moving.all()  # the learner's round replanned under way
    assert np.array_equal(kept, every[~moving])
    _, none_dropped, _ = aggregate(out, 2, drop_replans_above=100.0)
    assert np.array_equal(none_dropped, every)
    observations, _, _ = aggregate(out, 2)
    shortest = observations[RANGES_KEY].min(axis=1)
    near = float(np.median(shortest[moving]))  # keeps about half of the moving replans
    _, near_kept, _ = aggregate(out, 2, drop_replans_above=0.05, keep_near_replans=near)
    assert (moving & (shortest <= near)).any() and (moving & (shortest > near)).any()
    assert np.array_equal(near_kept, every[~moving | (shortest <= near)])
    with pytest.raises(ValueError, match="set drop_replans_above too"):
        tiny(out, keep_near_replans=0.1)
    with pytest.raises(ValueError, match="fraction of the beam range"):
        tiny(out, drop_replans_above=0.3, keep_near_replans=1.5)
    args = build_parser().parse_args(["--env", ENV, "--out", str(out), "--drop-replans-above",
                                      "0.3", "--keep-near-replans", "0.13"])
    assert settings_from_args(args).keep_near_replans == 0.13


def test_a_refit_fits_another_runs_labels_without_rolling_out(resumed, tmp_path) -> None:
    source, _ = resumed
    out = tmp_path / "refit"
    args = build_parser().parse_args(["--env", ENV, "--out", str(out), "--refit-from",
                                      str(source)])
    assert settings_from_args(args).refit_from == source.absolute()
    wider = replace(tiny(out, refit_from=source), fit=replace(tiny(out).fit, net_arch=(24,)))
    result = dagger(wider)
    assert not any(round_dir(out, i).joinpath("labels-v0").exists() for i in range(2))
    for i in range(2):
        mine = json.loads((round_dir(out, i) / "round.json").read_text())
        theirs = json.loads((round_dir(source, i) / "round.json").read_text())
        for key in ("beta", "episodes", "labels", "labels_total", "success_rate", "sources"):
            assert mine[key] == theirs[key]
        assert mine["fit_transitions"] == theirs["fit_transitions"]
    from agents.policies.sb3 import load_sb3_model

    assert load_sb3_model(result.policy_path).policy_kwargs["net_arch"] == [24]
    with pytest.raises(DaggerError, match="no finished round 2 to refit"):
        dagger(replace(tiny(tmp_path / "more", refit_from=source), rounds=3))
    with pytest.raises(ValueError, match="another run's folder"):
        tiny(source, refit_from=source)


def test_a_driver_drives_the_rounds_rolled_out_in_place_of_the_last_fit(resumed,
                                                                       tmp_path) -> None:
    from agents.policies.factory import make_policy

    _, other = resumed
    driver = other / "policy.zip"  # another run's policy
    out = tmp_path / "driven"
    args = build_parser().parse_args(["--env", ENV, "--out", str(out), "--driver",
                                      str(driver)])
    assert settings_from_args(args).driver == driver.absolute()
    result = dagger(tiny(out, beta=BetaSchedule(0.0), driver=driver))
    assert result.rounds[0].learner is None  # round 0: the expert's
    assert result.rounds[1].learner == str(driver) and result.rounds[1].learner_fraction == 1
    info = json.loads((round_dir(out, 1) / "round.json").read_text())
    assert info["learner"] == str(driver)
    env = Observation("lidar", beams=8).make_env(ENV, {})
    try:
        policy = make_policy(driver, env)
        for episode in load_round(out, 1).iterate_episodes():
            observations = episode.observations
            for k in range(len(episode.actions)):
                obs = {key: value[k] for key, value in observations.items()}
                assert np.allclose(episode.infos["executed_action"][k + 1], policy(obs),
                                   atol=1e-6)
    finally:
        env.close()
    with pytest.raises(ValueError, match="does not exist"):
        tiny(out, driver=tmp_path / "nothing.zip")
    with pytest.raises(ValueError, match="give one of them"):
        tiny(out, driver=driver, refit_from=other)


def test_moving_replans_need_recorded_speeds() -> None:
    class Episode:
        actions = np.zeros((2, 2))
        infos = {"label_source": np.array([-1, 1, 1])}

    class OldDataset:
        id = "labels-v0"
        episode_indices = np.arange(1)

        def iterate_episodes(self, indices):
            return iter([Episode()])

    with pytest.raises(LabelStoreError, match="before labels recorded the car's speed"):
        moving_replans(OldDataset(), 0.3)


def test_resume_keeps_finished_rounds(resumed, tmp_path) -> None:
    out, _ = resumed
    mtime = int((out.parent / "round0.mtime").read_text())
    assert (round_dir(out, 0) / "labels-v0").stat().st_mtime_ns == mtime
    with pytest.raises(DaggerError, match="other settings.*seed"):
        dagger(tiny(out, seed=8))


def test_rounds_are_seeded(resumed) -> None:
    a, b = resumed
    for i in range(2):
        da, db = load_round(a, i), load_round(b, i)
        for ea, eb in zip(da.iterate_episodes(), db.iterate_episodes(), strict=True):
            assert np.array_equal(ea.actions, eb.actions)
            for key in ea.observations:
                assert np.array_equal(ea.observations[key], eb.observations[key])
            for key in ea.infos:
                assert np.array_equal(ea.infos[key], eb.infos[key])
    from agents.policies.sb3 import load_sb3_model

    pa = load_sb3_model(a / "policy.zip").actor.state_dict()
    pb = load_sb3_model(b / "policy.zip").actor.state_dict()
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)


def _round(index: int, success: float | None, crash: float = 0.0) -> RoundResult:
    ev = None if success is None else {"episodes": 10, "seed": 1, "success_rate": success,
                                       "crash_rate": crash, "policy_ms_per_step": 1.0}
    return RoundResult(index, 1.0, 1, 1, 1, 0.0, 0.0, 0.0, {}, 0.0, 0.0, 0.0, 0.0, 0.0, ev)


def test_best_round_ranks_success_then_crashes_then_lateness() -> None:
    assert best_round([_round(0, 0.9), _round(1, 0.8), _round(2, 0.85)]).round_index == 0
    assert best_round([_round(0, 0.9, 0.1), _round(1, 0.9, 0.05), _round(2, 0.9, 0.1)]
                      ).round_index == 1
    assert best_round([_round(0, 0.9), _round(1, 0.9)]).round_index == 1
    with pytest.raises(ValueError, match=r"rounds \[1\] have no evaluation"):
        best_round([_round(0, 0.9), _round(1, None)])


def test_select_best_evaluates_the_rounds_and_returns_the_best(resumed, tmp_path,
                                                               monkeypatch) -> None:
    """A finished run resumed with ``select="best"``: each round is evaluated on the
    validation seeds, and the run returns round 0's policy when round 0 did better (its
    success is raised above the real evaluation's here, so the choice is not the last)."""
    import shutil

    import agents.learning.dagger as dagger_module

    out = tmp_path / "selected"
    shutil.copytree(resumed[0], out)
    last = json.loads((out / "run.json").read_text())
    assert last["select"] == "last" and last["selected_round"] == 1
    evaluate = dagger_module.evaluate_policy
    evaluated = []

    def round_0_best(settings, policy):
        report = evaluate(settings, policy)
        evaluated.append(policy.parent.name)
        return {**report, "success_rate": 1.0 if policy.parent.name == "round_00" else 0.5}

    monkeypatch.setattr(dagger_module, "evaluate_policy", round_0_best)
    result = dagger(tiny(out, eval_episodes=2, eval_seed=500, select="best"))
    assert evaluated == ["round_00", "round_01"] and result.selected_round == 0
    run = json.loads((out / "run.json").read_text())
    assert run["select"] == "best" and run["selected_round"] == 0
    assert (out / "policy.zip").read_bytes() == (round_dir(out, 0) / "policy.zip").read_bytes()
    for i in range(2):  # the finished rounds' records hold their validation
        info = json.loads((round_dir(out, i) / "round.json").read_text())
        assert (info["eval"]["episodes"], info["eval"]["seed"]) == (2, 500)
        report = json.loads((round_dir(out, i) / "eval.json").read_text())
        assert report["seed"] == 500 and report["success_rate"] == info["eval"]["success_rate"]
    with (out / "curve.csv").open(newline="") as f:  # and the curve shows it
        curve = list(csv.DictReader(f))
    assert [(r["eval_episodes"], r["success_rate"]) for r in curve] == [("2", "1.0"),
                                                                         ("2", "0.5")]
    dagger(tiny(out, eval_episodes=2, eval_seed=500, select="best"))
    assert len(evaluated) == 2  # evaluated once: a resumed run reuses the validation
    (round_dir(out, 1) / "policy.zip").unlink()  # as in a folder of committed records
    with pytest.raises(DaggerError, match="round 1 has no policy.zip"):
        dagger(tiny(out, eval_episodes=3, eval_seed=500, select="best"))
    with pytest.raises(ValueError, match="set eval_episodes"):
        tiny(out, select="best")
    with pytest.raises(ValueError, match="select must be one of"):
        tiny(out, select="first")


def test_mirrored_labels_fit_four_times_the_expert_labels(tmp_path) -> None:
    pytest.importorskip("highway_env")
    out = tmp_path / "mirrored"
    result = dagger(tiny(out, env_id="parking-v0", rounds=1, episodes=1, max_steps=6,
                         mirror_labels=True))
    info = json.loads((round_dir(out, 0) / "round.json").read_text())
    assert result.rounds[0].labels == info["labels_total"] == 6
    assert info["fit_transitions"] == 4 * 6
    with pytest.raises(ValueError, match="mirror_labels needs parking-v0"):
        tiny(tmp_path, mirror_labels=True)


def test_a_symmetrised_learner_drives_validates_and_is_returned(tmp_path) -> None:
    pytest.importorskip("highway_env")
    from agents.policies.factory import make_policy
    from agents.policies.symmetric import SymmetrisedPolicy

    out = tmp_path / "symmetrised"
    result = dagger(tiny(out, env_id="parking-v0", rounds=2, episodes=1, max_steps=6,
                         symmetrise=True, eval_episodes=1))
    assert result.rounds[1].learner_fraction > 0  # round 1: the learner drove
    assert json.loads(result.run_json.read_text())["symmetrise"] is True
    assert json.loads((round_dir(out, 1) / "eval.json").read_text())["symmetrised"] is True
    assert result.rounds[1].eval["symmetrised"] is True
    env = Observation("lidar", beams=8).make_env("parking-v0", {})
    try:
        assert isinstance(make_policy(result.policy_path, env), SymmetrisedPolicy)
    finally:
        env.close()
    with pytest.raises(ValueError, match="symmetrise needs parking-v0"):
        tiny(tmp_path, symmetrise=True)


def test_label_budget_stops_the_rounds(tmp_path) -> None:
    result = dagger(tiny(tmp_path / "budget", rounds=3, label_budget=15))
    assert [r.labels for r in result.rounds] == [15]
    assert result.rounds[0].labels_total == 15


def test_rollouts_stop_once_the_budget_is_in_hand(tmp_path, monkeypatch) -> None:
    import agents.learning.dagger as dagger_module

    real, ran = dagger_module.run_episodes, []

    def counted(settings, tasks):
        for episode in real(settings, tasks):
            ran.append(episode.record.index)
            yield episode

    monkeypatch.setattr(dagger_module, "run_episodes", counted)
    # the first episode's 12 steps hold the 10 labels: the other four never run
    result = dagger(tiny(tmp_path / "stop", rounds=1, episodes=5, label_budget=10))
    assert [r.labels for r in result.rounds] == [10] and result.rounds[0].episodes == 1
    assert ran == [0]


def test_cli_runs_and_refuses_bad_values(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = Path("cli")  # relative: Minari is given it absolute
    assert main(["--env", ENV, "--out", str(out), "--rounds", "1", "--episodes", "1",
                 "--max-steps", "5", "--epochs", "1", "--net", "8", "--beams", "4",
                 "--quiet"]) == 0
    assert "round 0: beta 1, 1 episodes, 5 labels" in capsys.readouterr().out
    assert (tmp_path / "cli" / "round_00" / "labels-v0" / "data" / "main_data.hdf5").is_file()
    with pytest.raises(SystemExit):
        main(["--env", ENV, "--out", str(out), "--beta-decay", "2", "--quiet"])
    assert "beta decay must be in [0, 1]" in capsys.readouterr().err
    args = build_parser().parse_args(["--env", ENV, "--out", "x", "--drop-replans-above", "0.3",
                                      "--keep-gear-speed", "0.4"])
    assert settings_from_args(args).drop_replans_above == 0.3
    assert settings_from_args(args).label.keep_gear_speed == 0.4
    assert settings_from_args(build_parser().parse_args(
        ["--env", ENV, "--out", "x"])).drop_replans_above is None
    assert main(["--env", "ParkEnv/Nowhere-v0", "--out", str(tmp_path / "x"),
                 "--quiet"]) == 2
    assert "Nowhere" in capsys.readouterr().err


def test_settings_refuse_bad_values(tmp_path) -> None:
    with pytest.raises(ValueError, match="episodes must be an int >= 1"):
        tiny(tmp_path, episodes=0)
    with pytest.raises(ValueError, match="max_steps"):
        tiny(tmp_path, max_steps=0)
    with pytest.raises(TypeError):
        tiny(tmp_path, planner={"no_such_field": 1})
    with pytest.raises(ValueError, match="drop_replans_above"):
        tiny(tmp_path, drop_replans_above=-0.1)
    assert math.isclose(tiny(tmp_path).beta(2), 0.25)


@pytest.mark.slow
def test_worker_processes_give_the_same_round(resumed, tmp_path) -> None:
    _, one_process = resumed
    two = tmp_path / "two"
    dagger(tiny(two, rounds=2, workers=2))
    for i in range(2):
        for ea, eb in zip(load_round(one_process, i).iterate_episodes(),
                          load_round(two, i).iterate_episodes(), strict=True):
            assert np.array_equal(ea.actions, eb.actions)
            assert np.array_equal(ea.infos["executed_action"], eb.infos["executed_action"])


def test_gradient_steps_set_the_epochs() -> None:
    fit = FitSettings(gradient_steps=1000, batch_size=100)
    assert fit.epochs_for(1000) == 100  # 10 minibatches an epoch
    assert fit.epochs_for(250_000) == 1  # at least one epoch
    assert FitSettings(epochs=7).epochs_for(10) == 7
    with pytest.raises(ValueError, match="gradient_steps"):
        FitSettings(gradient_steps=0)


def test_lidar_range_sets_the_range_of_the_env_family() -> None:
    from agents.learning.dagger import lidar_observation

    assert lidar_observation("parking-v0", "lidar", 16, 15.0).highway_range_m == 15.0
    bay = lidar_observation("ParkEnv/Bay-v0", "lidar", 16, 12.0)
    assert bay.park_env_range_m == 12.0 and bay.beams == 16
    assert lidar_observation("parking-v0", "lidar", 32, None) == Observation("lidar")
    with pytest.raises(ValueError, match="highway_range_m"):
        lidar_observation("parking-v0", "lidar", 32, -1.0)


def test_gear_head_flag_reaches_the_fit(tmp_path) -> None:
    args = build_parser().parse_args(["--env", ENV, "--out", str(tmp_path), "--gear-head",
                                      "--gear-weight", "0.5", "--start-heads"])
    fit = settings_from_args(args).fit
    assert fit.gear_head and fit.gear_weight == 0.5 and fit.start_heads
    assert not settings_from_args(build_parser().parse_args(
        ["--env", ENV, "--out", str(tmp_path)])).fit.gear_head


def test_expert_noise_moves_the_car_but_not_the_labels(tmp_path) -> None:
    """DART: the executed action is the label plus clipped noise, seeded by the episode;
    the labels are the expert's clean actions for the states the noise led to."""
    clean, noisy, again = (tmp_path / name for name in ("clean", "noisy", "again"))
    dagger(tiny(clean, rounds=1))
    dagger(tiny(noisy, rounds=1, expert_noise=0.3))
    dagger(tiny(again, rounds=1, expert_noise=0.3))
    for ec, en, ea in zip(load_round(clean, 0).iterate_episodes(),
                          load_round(noisy, 0).iterate_episodes(),
                          load_round(again, 0).iterate_episodes(), strict=True):
        executed = en.infos["executed_action"][1:]
        assert np.array_equal(ec.infos["executed_action"][1:], ec.actions)
        assert np.all(np.abs(executed) <= 1.0)
        assert np.abs(executed - en.actions).mean() > 0.1  # σ 0.3, some of it clipped
        assert np.array_equal(en.actions, ea.actions)  # seeded
        assert np.array_equal(executed, ea.infos["executed_action"][1:])
    with pytest.raises(ValueError, match="expert_noise"):
        tiny(tmp_path, expert_noise=-0.1)
    args = build_parser().parse_args(["--env", ENV, "--out", str(tmp_path),
                                      "--expert-noise", "0.2"])
    assert settings_from_args(args).expert_noise == 0.2


def test_a_run_recorded_before_a_setting_existed_resumes_with_its_default(tmp_path) -> None:
    from agents.learning.dagger import _check_out

    settings = tiny(tmp_path / "old")
    _check_out(settings)
    path = settings.out / "dagger.json"
    record = json.loads(path.read_text())
    del record["settings"]["expert_noise"], record["settings"]["label"]["rest_speed"]
    path.write_text(json.dumps(record))
    _check_out(settings)  # the missing settings are taken at their defaults
    with pytest.raises(DaggerError, match="expert_noise"):
        _check_out(replace(settings, expert_noise=0.2))
    with pytest.raises(DaggerError, match="label"):
        _check_out(replace(settings, label=LabelSettings(rest_speed=0.1)))


def test_the_labellers_expert_does_not_take_the_learner_for_noise() -> None:
    """A learner steering off the expert's commands (inside the tube) grows the error
    bound of an adapting expert, not that of the labeller's (fixed margin)."""
    def bound_after_weaving(settings: LabelSettings) -> float:
        env = Observation().make_env(ENV)
        try:
            obs, _ = env.reset(seed=0)
            labeller = ExpertLabeller(env, settings=settings)
            labeller.reset()
            for step in range(10):
                label = labeller.label(obs, learner_drove=step > 0)
                action = label.action.copy()
                action[1] = 0.3 * (-1) ** step  # weave: the steering is not the expert's
                obs, *_ = env.step(action)
            return labeller.expert._bound().at_rest_m
        finally:
            env.close()

    base = ExpertSettings().margin.error_at_rest_m
    assert bound_after_weaving(LabelSettings()) == base
    assert bound_after_weaving(LabelSettings(fixed_margin=False)) > 2 * base


def test_a_refit_sees_the_parked_neighbours_its_labels_were_stored_without(tmp_path) -> None:
    """Labels stored without ``neighbours`` get them from each episode's seed: the same
    numbers as a run that observed them online, and a refit on them acts in that env."""
    pytest.importorskip("highway_env")
    from agents.common.observations import NEIGHBOURS_KEY
    from agents.policies.factory import make_policy

    config = {"vehicles_count": 4}
    seen = Observation("lidar", beams=8, neighbours=3)
    run = {"env_id": "parking-v0", "rounds": 1, "episodes": 2, "max_steps": 5,
           "config": config}
    plain = dagger(tiny(tmp_path / "plain", **run))
    online = dagger(tiny(tmp_path / "online", observation=seen, **run))
    stored, labels, _ = aggregate(online.policy_path.parent, 1)
    assert stored[NEIGHBOURS_KEY].shape == (len(labels), 3, 5)
    assert np.all(stored[NEIGHBOURS_KEY][:, :, 0] == 1.0)  # four parked cars: three seen
    env = seen.make_env("parking-v0", config)
    try:
        derived, same_labels, _ = aggregate(plain.policy_path.parent, 1, scenes=env)
        np.testing.assert_array_equal(same_labels, labels)
        np.testing.assert_array_equal(derived[NEIGHBOURS_KEY], stored[NEIGHBOURS_KEY])
        refit = dagger(tiny(tmp_path / "refit", observation=seen,
                            refit_from=plain.policy_path.parent, **run))
        policy = make_policy(refit.policy_path, env)
        obs, _ = env.reset(seed=5)
        assert policy(obs).shape == (2,)
    finally:
        env.close()


def test_the_expert_takes_over_before_a_learners_crash(tmp_path, monkeypatch) -> None:
    """``recoveries``: each crash of a learner-driven episode is followed by the expert's
    drives from the crash step and the steps before it, replayed exactly; those that do
    not crash are labelled and counted against the budget, the rollout rates are not."""
    from agents.learning.dagger import RolloutWorker

    def full_lock(self, path):  # seed 7: into the wall at step 9; seed 8: no crash
        return None if path is None else (lambda obs: np.array([0.5, -1.0], np.float32))

    monkeypatch.setattr(RolloutWorker, "learner", full_lock)
    out = tmp_path / "recover"
    result = dagger(tiny(out, seed=5, beta=BetaSchedule(0.0), recoveries=3, max_steps=20))
    info = json.loads((round_dir(out, 1) / "round.json").read_text())
    assert info["crash_rate"] == 0.5 and info["episodes"] == 2  # the learner's rollouts
    dataset = load_round(out, 1)
    metas = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
    assert metas[0]["seed"] == 7 and metas[0]["crashed"]  # the crashed episode first
    takeovers = [m for m in metas if "takeover_step" in m]
    # from the crash step the expert crashes too (not kept); from the two before it parks
    assert [m["takeover_step"] for m in takeovers] == [8, 7]
    assert info["recoveries"] == 2 == result.rounds[1].recoveries
    assert info["recovery_labels"] == sum(int(m["steps"]) for m in takeovers)
    assert info["labels"] == dataset.total_steps
    episodes = list(dataset.iterate_episodes())
    crashed = episodes[0]
    assert int(np.argmax(crashed.infos["crashed"][1:])) == 9
    for episode, meta in zip(episodes[1:3], takeovers, strict=True):
        step = int(meta["takeover_step"])
        assert meta["seed"] == 7 and meta["crash_step"] == 9 and not meta["crashed"]
        for key, value in episode.observations.items():  # the replay reached that state
            np.testing.assert_array_equal(value[0], crashed.observations[key][step])
        assert episode.infos["learner_acted"][0] and not episode.infos["learner_acted"][1:].any()
        np.testing.assert_array_equal(episode.infos["executed_action"][1:], episode.actions)
    with pytest.raises(ValueError, match="give one of them"):
        tiny(out, recoveries=1, refit_from=tmp_path / "other")
    with pytest.raises(ValueError, match="recoveries"):
        tiny(out, recoveries=-1)
    args = build_parser().parse_args(["--env", ENV, "--out", str(out), "--recoveries", "2"])
    assert settings_from_args(args).recoveries == 2
