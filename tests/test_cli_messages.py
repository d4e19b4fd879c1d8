"""What a new user meets at the command line: a missing extra, a mistyped config key or
scene, ``--help`` and the demos' output folders. Each mistake ends in one line that says
what to do, with exit status 2, never a traceback.

Missing packages are simulated, never uninstalled: in-process by putting ``None`` in
``sys.modules`` (Python's own way to block an import), in a subprocess by a
``sitecustomize`` that refuses the imports.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BC_BAY = ROOT / "benchmarks" / "baselines" / "bc" / "bay"
RL_MODULES = ("torch", "stable_baselines3", "sb3_contrib", "tensorboard")

BLOCKER = '''
import os, sys
BLOCKED = tuple(n for n in os.environ.get("BLOCK_MODULES", "").split(",") if n)
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None
sys.meta_path.insert(0, Blocker())
'''


def _block(monkeypatch: pytest.MonkeyPatch, *modules: str) -> None:
    for name in modules:
        monkeypatch.setitem(sys.modules, name, None)


def _one_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


# ------------------------------------------------------------------- missing extras
def test_collect_without_minari_names_the_data_extra(tmp_path, monkeypatch, capsys) -> None:
    from agents.learning import collect

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    _block(monkeypatch, "minari")
    status = collect.main(["--env", "ParkEnv/PaperReverse-v0", "--episodes", "1",
                           "--out", "t/x-v0", "--workers", "1", "--quiet"])
    assert status == 2
    line = _one_line(capsys.readouterr().err)
    assert "minari" in line and "pip install -e '.[data]'" in line
    assert not (tmp_path / "datasets").exists()


def test_train_rl_without_torch_names_the_rl_extra(tmp_path, monkeypatch, capsys) -> None:
    from agents.learning import train_rl

    _block(monkeypatch, *RL_MODULES)
    status = train_rl.main(["--algo", "tqc", "--env", "parking-v0", "--steps", "10",
                            "--out", str(tmp_path / "rl"), "--quiet"])
    assert status == 2
    line = _one_line(capsys.readouterr().err)
    assert "torch, stable_baselines3, sb3_contrib" in line
    assert "pip install -e '.[rl]'" in line
    assert not (tmp_path / "rl").exists()


def test_train_rl_without_tensorboard_offers_no_tensorboard(tmp_path, monkeypatch,
                                                            capsys) -> None:
    from agents.learning import train_rl

    _block(monkeypatch, "tensorboard")
    status = train_rl.main(["--algo", "sac", "--env", "parking-v0", "--steps", "10",
                            "--out", str(tmp_path / "rl"), "--quiet"])
    assert status == 2
    line = _one_line(capsys.readouterr().err)
    assert "'.[rl]'" in line and "--no-tensorboard" in line


def test_train_bc_without_torch_and_minari_names_both_extras(tmp_path, monkeypatch,
                                                             capsys) -> None:
    from agents.learning import train_bc

    _block(monkeypatch, "torch", "minari")
    status = train_bc.main(["--dataset", "t/x-v0", "--out", str(tmp_path / "bc"), "--quiet"])
    assert status == 2
    line = _one_line(capsys.readouterr().err)
    assert "torch, minari" in line and "pip install -e '.[rl,data]'" in line


def test_evaluate_a_learned_policy_without_sb3(monkeypatch, capsys) -> None:
    from agents.evaluation import evaluate

    _block(monkeypatch, "stable_baselines3")
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["--policy", str(BC_BAY), "--env", "ParkEnv/Bay-v0", "--episodes", "1",
                       "--quiet"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "stable_baselines3" in err.splitlines()[-1]
    assert "pip install -e '.[rl]'" in err.splitlines()[-1]


def test_benchmark_checks_the_rl_extra_before_any_output_or_worker(tmp_path, monkeypatch,
                                                                   capsys) -> None:
    from agents.benchmark import run

    _block(monkeypatch, *RL_MODULES)
    out = tmp_path / "bench"
    with pytest.raises(SystemExit) as exit_:
        run.main(["--quick", "--out", str(out), "--quiet"])
    assert exit_.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert ("agents.benchmark (methods sb3, bc, bc_lidar, dagger, sb3_lidar, dagger_vote) "
            "needs torch") in last
    assert "pip install -e '.[rl]'" in last
    assert "--methods scvx_linear,scvx_rs,rs_blind" in last
    assert not out.exists()
    # the experts alone need no torch
    run.check_requirements(run.BenchmarkSettings(out=out, methods=("scvx_rs", "rs_blind")))


def _run_blocked(args: Sequence[str], blocked: Sequence[str], tmp_path: Path
                 ) -> subprocess.CompletedProcess[str]:
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = {**os.environ, "PYTHONPATH": str(site), "BLOCK_MODULES": ",".join(blocked),
           "MINARI_DATASETS_PATH": str(tmp_path / "datasets"), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "agents", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL, check=False)


def test_blocked_imports_end_in_one_line_in_a_fresh_process(tmp_path) -> None:
    """End to end, as a user without the extras sees it: the benchmark starts no worker
    (no worker traceback, no BrokenProcessPool), train-bc prints one line."""
    bench = _run_blocked(["benchmark", "--quick", "--out", "bench", "--quiet"], RL_MODULES,
                         tmp_path)
    assert bench.returncode == 2, bench.stderr
    assert "Traceback" not in bench.stderr and "BrokenProcessPool" not in bench.stderr
    assert "pip install -e '.[rl]'" in bench.stderr.splitlines()[-1]
    assert not (tmp_path / "bench").exists()

    bc = _run_blocked(["train-bc", "--dataset", "t/x-v0", "--out", "bc"], ("torch",), tmp_path)
    assert bc.returncode == 2, bc.stderr
    assert "pip install -e '.[rl]'" in _one_line(bc.stderr)


def test_require_words_the_message(monkeypatch) -> None:
    from agents.common.extras import MissingExtraError, is_installed, require

    assert is_installed("numpy")
    require("numpy users", "torch")  # installed here: no error
    _block(monkeypatch, "ray")
    assert not is_installed("ray")
    with pytest.raises(MissingExtraError, match=r"^x needs ray, not installed \(the 'data' "
                                                r"extra\): pip install -e '\.\[data\]'; h$"):
        require("x", "ray", hint="h")


# ------------------------------------------------------------- unknown keys and scenes
def test_unknown_park_env_config_key_suggests_the_right_one() -> None:
    from agents.common.envs import EnvConfigError, EnvIdError, check_env_config, make_env

    with pytest.raises(EnvConfigError, match=r"'randomise' \(did you mean 'randomize'\?\); "
                                             r"valid config keys: scene, .*randomize"):
        make_env("ParkEnv/Bay-v0", {"randomise": False})
    with pytest.raises(EnvIdError, match="unknown config key 'wat'; valid"):
        check_env_config("ParkEnv/PaperReverse-v0", {"wat": 1})
    check_env_config("ParkEnv/PaperReverse-v0", {"randomize": False, "max_episode_steps": 10})


def test_unknown_highway_env_config_key_is_refused() -> None:
    from agents.common.envs import EnvConfigError, check_env_config, make_env

    with pytest.raises(EnvConfigError, match=r"'vehicle_count' \(did you mean "
                                             r"'vehicles_count'\?\)"):
        make_env("parking-v0", {"vehicle_count": 3})
    check_env_config("parking-v0", {"vehicles_count": 3})


def test_parking_env_names_an_unknown_keyword_and_scene() -> None:
    from park_env.envs.parking import ParkingEnv

    with pytest.raises(TypeError, match=r"unknown ParkingEnv keyword 'randomise' "
                                        r"\(did you mean 'randomize'\?\)"):
        ParkingEnv(scene="bay", randomise=False)
    with pytest.raises(ValueError, match=r"unknown scene 'bays' \(did you mean 'bay'\?\); "
                                         r"valid scenes: paper_reverse"):
        ParkingEnv(scene="bays")


def test_evaluate_with_a_mistyped_config_key_is_one_line(capsys) -> None:
    from agents.evaluation import evaluate

    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["--env", "ParkEnv/Bay-v0", "--episodes", "1", "--quiet",
                       "--config", '{"randomise": false}'])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "did you mean 'randomize'?" in err.splitlines()[-1]


def test_collect_refuses_a_mistyped_config_key_before_starting_workers(tmp_path, monkeypatch,
                                                                       capsys) -> None:
    from agents.learning import collect

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    status = collect.main(["--env", "parking-v0", "--episodes", "2", "--workers", "2",
                           "--out", "t/x-v0", "--quiet", "--config", '{"vehicle_count": 3}'])
    assert status == 2
    assert "did you mean 'vehicles_count'?" in _one_line(capsys.readouterr().err)


def test_park_env_demo_names_an_unknown_scene(capsys) -> None:
    from park_env import demo

    with pytest.raises(SystemExit) as exit_:
        demo.main(["--scenes", "bays"])
    assert exit_.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "unknown scene 'bays' (did you mean 'bay'?)" in last


# ------------------------------------------------------------------ output folders
def test_park_env_demo_keeps_out_of_the_main_jobs_folder(tmp_path, monkeypatch, capsys) -> None:
    from park_env import demo

    monkeypatch.chdir(tmp_path)
    assert demo.main(["--scenes", "paper_reverse"]) == 0
    assert (tmp_path / "out" / "park_env_demo" / "paper_reverse.png").is_file()
    assert not (tmp_path / "out" / "demo").exists()  # the main job's (agents.demo) folder


# -------------------------------------------------------------------------- --help
def _help(main: Callable[[list[str]], object], capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


def _options(text: str) -> dict[str, str]:
    """Option -> its help text, from an argparse help screen."""
    entries: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        match = re.match(r"^  (-{1,2}[\w-]+)", line)
        if match:
            current = match.group(1)
            entries[current] = line
        elif current and line.startswith("    "):
            entries[current] += " " + line.strip()
        elif not line.strip():
            current = None
    return entries


def _required(text: str) -> set[str]:
    """The options the usage lists outside brackets."""
    usage = text.split("\n\n")[0]
    while re.search(r"\[[^\[\]]*\]", usage):
        usage = re.sub(r"\[[^\[\]]*\]", "", usage)
    return set(re.findall(r"(--[\w-]+)", usage))


def _mains() -> dict[str, Callable[[list[str]], object]]:
    from agents import demo
    from agents.benchmark import run
    from agents.evaluation import evaluate
    from agents.learning import collect, dagger, train_bc, train_rl
    from park_env import demo as park_env_demo

    return {"agents.demo": demo.main, "agents.evaluate": evaluate.main,
            "agents.dagger": dagger.main,
            "agents.collect": collect.main, "agents.train_rl": train_rl.main,
            "agents.train_bc": train_bc.main, "agents.benchmark": run.main,
            "park_env.demo": park_env_demo.main}


@pytest.mark.parametrize("command", sorted(_mains()))
def test_help_shows_every_default(command: str, capsys) -> None:
    text = _help(_mains()[command], capsys)
    options = _options(text)
    required = _required(text)
    assert options, text
    missing = [opt for opt, entry in options.items()
               if opt not in ("-h", *required) and "(default:" not in entry]
    assert missing == [], text
    assert not any("(default: None)" in options[opt] for opt in required)
    if command == "agents.demo":
        assert "(default: out/demo)" in text


def test_a_run_that_fails_before_any_episode_draws_no_plots(tmp_path, monkeypatch,
                                                            caplog) -> None:
    """The tables of a failed run are written; plots of no episodes are not attempted
    (they crashed on the kerb scene's one placeholder row)."""
    from agents.benchmark import run

    def fail(task: run.Task) -> run.TaskResult:
        raise run.BenchmarkError("a worker failed")

    monkeypatch.setattr(run, "run_task", fail)
    settings = run.BenchmarkSettings(out=tmp_path / "b", episodes=1, scenes=("parallel",),
                                     methods=("scvx_linear", "scvx_rs"), workers=1,
                                     progress=False)
    with pytest.raises(run.BenchmarkError):
        run.run_benchmark(settings)
    assert (tmp_path / "b" / "results.md").is_file()
    assert not list((tmp_path / "b").glob("*.png"))
    assert "could not draw the plots" not in caplog.text


def test_field_flags_take_defaults_and_names_from_the_settings() -> None:
    import argparse
    from dataclasses import dataclass

    from agents.common.cli import FieldFlag, add_field_flags, field_values, parse_net

    @dataclass(frozen=True)
    class Net:
        net_arch: tuple[int, ...] = (64, 64)
        gamma: float = 0.9

    @dataclass(frozen=True)
    class Run:
        out: str
        seed: int = 3

    flags = (FieldFlag("--net", "net_arch", parse_net, "widths"),
             FieldFlag("--gamma", "gamma", float, "discount"),
             FieldFlag("--seed", "seed", int, "seed"))
    parser = argparse.ArgumentParser()
    add_field_flags(parser, flags, Net, Run)
    args = parser.parse_args(["--seed", "7"])
    assert Net(**field_values(args, flags, Net)) == Net()  # the defaults, the tuple parsed
    assert Run(out="x", **field_values(args, flags, Run)) == Run(out="x", seed=7)
    args = parser.parse_args(["--net", "8,8", "--gamma", "0.5"])
    assert field_values(args, flags, Net) == {"net_arch": (8, 8), "gamma": 0.5}
    with pytest.raises(ValueError, match="--out: no default for field 'out'"):
        add_field_flags(argparse.ArgumentParser(), (FieldFlag("--out", "out", str, ""),), Run)


def test_training_commands_map_every_flag_to_its_setting(monkeypatch) -> None:
    from agents.learning import train_bc, train_rl

    seen: dict[str, tuple] = {}

    def capture(key: str) -> Callable[..., object]:
        def stop(*args: object, **kwargs: object) -> object:
            seen[key] = args
            raise ValueError("stop")  # main reports it in one line and exits 2
        return stop

    monkeypatch.setattr(train_rl, "train", capture("rl"))
    argv = ["--algo", "tqc", "--env", "ParkEnv/Bay-v0", "--steps", "9", "--out", "o",
            "--net", "4,4", "--batch", "2", "--lr", "0.5", "--gamma", "0.7", "--tau", "0.2",
            "--buffer-size", "99", "--n-sampled-goal", "1", "--learning-starts", "5",
            "--seed", "6", "--eval-freq", "3", "--eval-episodes", "4", "--eval-seed", "8",
            "--checkpoint-freq", "0", "--threads", "1", "--verbose", "2"]
    assert train_rl.main(argv) == 2
    run, hyper = seen["rl"]
    assert (hyper.net_arch, hyper.batch_size, hyper.learning_rate, hyper.gamma, hyper.tau,
            hyper.buffer_size, hyper.n_sampled_goal, hyper.learning_starts) == \
        ((4, 4), 2, 0.5, 0.7, 0.2, 99, 1, 5)
    assert (run.seed, run.eval_freq, run.eval_episodes, run.eval_seed, run.checkpoint_freq,
            run.threads, run.verbose, run.device) == (6, 3, 4, 8, 0, 1, 2, "cpu")

    monkeypatch.setattr(train_bc, "train_bc", capture("bc"))
    assert train_bc.main(["--dataset", "d", "--out", "o", "--epochs", "2", "--episodes",
                          "3", "--algo", "tqc", "--weight-decay", "0.1", "--val-fraction",
                          "0.2", "--seed", "4", "--net", "8"]) == 2
    (bc,) = seen["bc"]
    assert (bc.epochs, bc.episodes, bc.algo, bc.weight_decay, bc.val_fraction, bc.seed,
            bc.net_arch, bc.batch_size) == (2, 3, "tqc", 0.1, 0.2, 4, (8,), 256)
    assert not bc.gear_head
    seen.clear()
    assert train_bc.main(["--dataset", "d", "--out", "o", "--gear-head", "--gear-weight",
                          "0.3"]) == 2
    (bc,) = seen["bc"]
    assert bc.gear_head and bc.gear_weight == 0.3
