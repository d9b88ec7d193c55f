"""The pool cache (wrenchcal.cache): hits equal misses, keys, damaged entries, --no-cache, concurrency, no pickles."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal import cache
from wrenchcal.cli import main
from wrenchcal.jacobian import analyse_pool
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools

ROBOT_FILE = Path(__file__).resolve().parents[1] / "src" / "wrenchcal" / "robots" / "ur5e.toml"


@pytest.fixture
def folder(tmp_path, monkeypatch) -> Path:
    """An empty cache folder of this test's own, the cache on."""
    path = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV_FOLDER, str(path))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    cache.set_enabled(None)
    return path


@pytest.fixture(scope="module")
def ur5e():
    return get_robot("ur5e")


def entry_files(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz")) if folder.is_dir() else []


def run(args: list[str]):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return result


def assert_same_pool(a, b) -> None:
    assert (a.name, a.dropped_positions) == (b.name, b.dropped_positions)
    for field in ("q", "position", "orientation", "layer"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), field


def test_a_hit_returns_the_arrays_of_a_miss_and_moves_the_generator_on_alike(folder, ur5e) -> None:
    reference_rng = np.random.default_rng(3)
    reference = make_pools(ur5e, 300, reference_rng)
    after = [np.random.default_rng(3) for _ in range(2)]
    miss = cache.make_pools(ur5e, 300, after[0])
    assert len(entry_files(folder)) == 1
    hit = cache.make_pools(ur5e, 300, after[1])
    for pools in (miss, hit):
        for got, want in zip(pools, reference):
            assert_same_pool(got, want)
    # the generator is left where sampling leaves it: the next draw is the same
    next_draws = [rng.random(4) for rng in (reference_rng, *after)]
    assert all(np.array_equal(d, next_draws[0]) for d in next_draws)


def test_a_cached_analysis_equals_the_computed_one(folder, ur5e) -> None:
    whole, _ = make_pools(ur5e, 300, np.random.default_rng(1))
    ident, blocks = analyse_pool(ur5e, whole)
    for _ in range(2):  # miss, then hit
        got_ident, got_blocks = cache.analyse_pool(ur5e, whole)
        assert got_ident.as_dict() == ident.as_dict()
        assert (got_ident.identifiable, got_ident.identifiable_names, got_ident.eliminated, got_ident.rank) == (ident.identifiable, ident.identifiable_names, ident.eliminated, ident.rank)
        for name in ("singular_values", "scale"):
            assert getattr(got_ident, name).tobytes() == getattr(ident, name).tobytes()
        assert got_blocks.blocks.tobytes() == blocks.blocks.tobytes() and got_blocks.blocks.shape == blocks.blocks.shape
        assert np.array_equal(got_blocks.free, blocks.free) and got_blocks.free.dtype == np.intp
        assert got_blocks.scale.tobytes() == blocks.scale.tobytes()
    assert len(entry_files(folder)) == 1


@pytest.mark.parametrize("fit", ["all", "payload"])
def test_a_cached_parameter_selection_equals_the_computed_one(folder, ur5e, fit) -> None:
    from wrenchcal.calibrate import CalibrateSettings, _select_parameters, select_parameters

    settings = CalibrateSettings(reference_pool=300, seed=4)
    computed = _select_parameters(ur5e, settings, fit, True)
    assert computed.fixed  # gravity leaves something out: the reasons travel through the entry
    for _ in range(2):  # miss, then hit
        got = select_parameters(ur5e, settings, fit)
        assert got.free.tobytes() == computed.free.tobytes() and got.free.dtype == np.intp
        assert (got.fit, list(got.fixed.items())) == (computed.fit, list(computed.fixed.items()))
    assert len([p for p in entry_files(folder) if p.name.startswith("selection-")]) == 1
    # another seed of the reference pool, or no reasons asked for, is another entry
    select_parameters(ur5e, CalibrateSettings(reference_pool=300, seed=5), fit)
    assert select_parameters(ur5e, settings, fit, explain=False).fixed == {k: v for k, v in computed.fixed.items() if fit == "payload" and "--fit payload" in v}
    assert len([p for p in entry_files(folder) if p.name.startswith("selection-")]) == 3


def test_keys_follow_the_robot_file_the_seed_and_the_size(tmp_path, ur5e) -> None:
    def key(robot, size: int, seed: int) -> str:
        return cache.entry_key("pools", robot, {"pool_size": size, "rng": cache._generator_state(np.random.default_rng(seed))})

    copy = tmp_path / "arm.toml"
    copy.write_text(ROBOT_FILE.read_text())
    arm = get_robot(str(copy))
    base = key(arm, 300, 0)
    assert key(get_robot(str(copy)), 300, 0) == base  # the same file read again: the same key
    assert "\nmass_kg = 1.0\n" in ROBOT_FILE.read_text()
    copy.write_text(ROBOT_FILE.read_text().replace("\nmass_kg = 1.0\n", "\nmass_kg = 1.001\n"))
    heavier = get_robot(str(copy))
    assert heavier.params.nominal[heavier.params.index["m"]] != arm.params.nominal[arm.params.index["m"]]
    assert key(heavier, 300, 0) != base
    assert key(arm, 300, 1) != base
    assert key(arm, 301, 0) != base
    assert key(ur5e, 300, 0) != key(get_robot("panda"), 300, 0)


def test_the_folder_comes_from_WRENCHCAL_CACHE(folder) -> None:
    assert cache.cache_folder() == folder


@pytest.mark.parametrize("damage", ["flipped bytes", "truncated", "tampered array"])
def test_a_damaged_entry_is_rebuilt_with_one_line(folder, ur5e, damage, capsys) -> None:
    reference = make_pools(ur5e, 300, np.random.default_rng(0))
    cache.make_pools(ur5e, 300, np.random.default_rng(0))
    (path,) = entry_files(folder)
    data = path.read_bytes()
    if damage == "flipped bytes":
        middle = len(data) // 2
        path.write_bytes(data[:middle] + bytes(b ^ 0xFF for b in data[middle : middle + 64]) + data[middle + 64 :])
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 3])
    else:  # a well-formed archive whose content no longer matches its checksum
        with np.load(path, allow_pickle=False) as stored:
            arrays = {name: stored[name] for name in stored.files}
        arrays["whole_q"] = arrays["whole_q"] + 1e-9
        with zipfile.ZipFile(path, "w") as archive:
            for name, array in arrays.items():
                with archive.open(f"{name}.npy", "w") as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)
    capsys.readouterr()
    rebuilt = cache.make_pools(ur5e, 300, np.random.default_rng(0))
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"wrenchcal: cache entry {path} was corrupt") and lines[0].endswith("; rebuilt"), lines
    for got, want in zip(rebuilt, reference):
        assert_same_pool(got, want)
    assert cache.load_entry(*path.stem.rsplit("-", 1)) is not None  # the rebuilt entry is whole again
    assert capsys.readouterr().err == ""


def test_no_cache_writes_nothing(folder, tmp_path, monkeypatch) -> None:
    out = tmp_path / "out"
    out.mkdir()
    run(["identifiability", "--robot", "ur5e", "--pool-size", "300", "--no-cache", "--json", str(out / "a.json")])
    run(["select", "--robot", "ur5e", "--pool-size", "300", "--n", "20", "--no-cache", "--out", str(out / "s.csv")])
    assert not folder.exists()
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    run(["identifiability", "--robot", "ur5e", "--pool-size", "300", "--json", str(out / "b.json")])
    assert not folder.exists()
    monkeypatch.delenv(cache.ENV_DISABLE)
    run(["identifiability", "--robot", "ur5e", "--pool-size", "300", "--json", str(out / "c.json")])
    assert len(entry_files(folder)) == 2  # the pools and their analysis
    assert (out / "a.json").read_bytes() == (out / "b.json").read_bytes() == (out / "c.json").read_bytes()


COMMANDS = {
    "identifiability": ["identifiability", "--pool-size", "400", "--json", "{out}/ident.json"],
    "select": ["select", "--index", "O1", "--n", "30", "--pool-size", "400", "--out", "{out}/sel.csv", "--pool-out", "{out}/pool.csv", "--json", "{out}/sel.json"],
    "plan": ["plan", "--n", "20", "--pool-size", "400", "--seed", "2", "--out", "{out}/plan.csv"],
}


#: The default run keeps one command; the others (seconds each) run with the slow tests.
_SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    ("command", "robot"),
    [("identifiability", "ur5e"), pytest.param("select", "medrue", marks=_SLOW), pytest.param("select", "ur5e", marks=_SLOW), pytest.param("plan", "medrue", marks=_SLOW), pytest.param("plan", "ur5e", marks=_SLOW)],
)
def test_command_outputs_are_identical_without_the_cache_cold_and_warm(folder, tmp_path, robot, command) -> None:
    outputs = {}
    for run_name, extra in (("no-cache", ["--no-cache"]), ("cold", []), ("warm", [])):
        out = tmp_path / run_name
        out.mkdir()
        run([arg.format(out=out) for arg in COMMANDS[command]] + ["--robot", robot] + extra)
        outputs[run_name] = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
        if run_name == "no-cache":
            assert not folder.exists()
    assert outputs["no-cache"] and outputs["no-cache"] == outputs["cold"] == outputs["warm"]
    assert entry_files(folder)


@pytest.mark.slow
def test_two_processes_filling_one_entry_at_once_both_succeed(folder, tmp_path) -> None:
    env = dict(os.environ, **{cache.ENV_FOLDER: str(folder)})
    args = [sys.executable, "-c", "from wrenchcal.cli import main; main()", "identifiability", "--robot", "ur5e", "--pool-size", "1000", "--json"]
    processes = [subprocess.Popen(args + [str(tmp_path / f"{k}.json")], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in range(2)]
    results = [(p.wait(timeout=120), *p.communicate()) for p in processes]
    assert [code for code, _, _ in results] == [0, 0], results
    assert results[0][1] == results[1][1]
    assert (tmp_path / "0.json").read_bytes() == (tmp_path / "1.json").read_bytes()
    assert all("cache" not in err for _, _, err in results), results  # nobody saw a half-written entry
    files = entry_files(folder)
    assert len(files) == 2 and not [p for p in folder.iterdir() if p.suffix == ".tmp"]
    for path in files:
        assert cache.load_entry(*path.stem.rsplit("-", 1)) is not None


@pytest.mark.slow
def test_entries_hold_no_pickles(folder, tmp_path) -> None:
    run(["select", "--robot", "ur5e", "--pool-size", "300", "--n", "20", "--out", str(tmp_path / "s.csv")])
    run(["plan", "--robot", "ur5e", "--pool-size", "300", "--n", "20", "--out", str(tmp_path / "p.csv")])
    files = entry_files(folder)
    assert {p.stem.rsplit("-", 1)[0] for p in files} == {"pools", "analysis", "recording-blocks", "greedy", "selection"}  # plan keeps its parameter selection
    assert len([p for p in files if p.name.startswith("greedy-")]) == 2  # select's and plan's blocks differ
    for path in files:
        with np.load(path, allow_pickle=False) as stored:
            assert all(not stored[name].dtype.hasobject for name in stored.files)


def test_an_unwritable_cache_folder_never_fails_a_command(tmp_path, monkeypatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(cache.ENV_FOLDER, str(blocker / "cache"))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    cache._reported_folders.clear()
    result = CliRunner().invoke(main, ["identifiability", "--robot", "ur5e", "--pool-size", "300", "--json", str(tmp_path / "a.json")])
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if "cache folder" in line]
    assert len(notes) == 1 and notes[0].startswith("wrenchcal: cache folder") and "going on without the cache" in notes[0]
    assert (tmp_path / "a.json").is_file()


def test_the_least_recently_used_entries_go_when_the_folder_is_full(folder, ur5e, monkeypatch) -> None:
    for seed in range(3):
        cache.make_pools(ur5e, 100, np.random.default_rng(seed))
    first, second, third = sorted(entry_files(folder), key=lambda p: p.stat().st_mtime_ns)
    os.utime(first, (1, 1))
    os.utime(second, (2, 2))
    os.utime(third, (3, 3))
    cache.make_pools(ur5e, 100, np.random.default_rng(0))  # a hit on the oldest: now the most recent
    assert first.stat().st_mtime > 3
    monkeypatch.setattr(cache, "MAX_CACHE_BYTES", 3 * max(p.stat().st_size for p in (first, second, third)) + 1000)  # room for three
    cache.make_pools(ur5e, 100, np.random.default_rng(3))  # a fourth entry: the least recently used goes
    assert not second.exists() and first.exists() and third.exists() and len(entry_files(folder)) == 3


def test_a_kept_greedy_order_is_the_computed_one_and_follows_the_blocks(folder) -> None:
    from wrenchcal.design import greedy_order

    rng = np.random.default_rng(70)
    blocks = rng.standard_normal((300, 6, 8))
    computed = greedy_order(blocks, 12)
    miss = cache.greedy_order(blocks, 12)
    assert len(entry_files(folder)) == 1
    hit = cache.greedy_order(blocks, 12)
    assert len(entry_files(folder)) == 1
    np.testing.assert_array_equal(miss, computed)
    np.testing.assert_array_equal(hit, computed)
    assert hit.dtype == np.intp
    np.testing.assert_array_equal(cache.greedy_order(blocks, 5), computed[:5])  # a prefix of the kept order
    assert len(entry_files(folder)) == 1
    longer = cache.greedy_order(blocks, 20)  # longer than kept: computed, and kept instead
    np.testing.assert_array_equal(longer, greedy_order(blocks, 20))
    np.testing.assert_array_equal(longer[:12], computed)
    assert len(entry_files(folder)) == 1
    with np.load(entry_files(folder)[0]) as stored:
        assert stored["order"].shape == (20,)
    other = blocks.copy()
    other[5, 0, 0] += 1e-9  # any change of the blocks is another entry
    cache.greedy_order(other, 12)
    assert len(entry_files(folder)) == 2
    with pytest.raises(ValueError, match="n must be an integer"):
        cache.greedy_order(blocks, 2.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n must be an integer"):
        cache.greedy_order(blocks, None)  # type: ignore[arg-type]
