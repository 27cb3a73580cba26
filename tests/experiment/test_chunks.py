"""A protocol run in chunks (`lsevo run --robots --repetitions`) is the protocol run whole."""

import pandas as pd

from lsevo import cli
from lsevo.store import results

CONFIG = """
[experiment]
learners = ["random", "revde"]
robots = ["spider", "gecko", "snake"]
repetitions = 2
budget = 30
trial_seconds = 0.25
seed = 4
[simulation]
impl = "c"
"""


def test_chunks_by_robot_give_the_whole_runs_rows(tmp_path):
    path = tmp_path / "protocol.toml"
    path.write_text(CONFIG)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "whole"), "--quiet"]) in (0, None)
    chunks = [tmp_path / "a", tmp_path / "b"]
    for out, robots in zip(chunks, ("snake", "spider,gecko"), strict=True):
        argv = ["run", str(path), "--out", str(out), "--robots", robots, "--quiet"]
        assert cli.main(argv) in (0, None)
    whole, _ = results.load(tmp_path / "whole")
    joined, manifest = results.load(chunks)
    assert manifest["config"]["experiment"]["robots"] == ["snake", "spider", "gecko"]
    pd.testing.assert_frame_equal(
        joined.sort_values(list(results.KEY)).reset_index(drop=True),
        whole.sort_values(list(results.KEY)).reset_index(drop=True),
    )


def test_fewer_repetitions_are_the_first_repetitions(tmp_path):
    path = tmp_path / "protocol.toml"
    path.write_text(CONFIG)
    argv = ["run", str(path), "--out", str(tmp_path / "one"), "--robots", "gecko"]
    assert cli.main([*argv, "--repetitions", "1", "--quiet"]) in (0, None)
    assert cli.main(
        ["run", str(path), "--out", str(tmp_path / "two"), "--robots", "gecko", "--quiet"]
    ) in (0, None)
    one, _ = results.load(tmp_path / "one")
    two, _ = results.load(tmp_path / "two")
    first = two[two.repetition == 0].reset_index(drop=True)
    pd.testing.assert_frame_equal(one.reset_index(drop=True), first)


def test_an_archive_keeps_every_fitness_and_each_runs_best_and_reports_the_same(tmp_path):
    import filecmp

    import pytest

    from lsevo.analysis.measures import best_evaluation
    from lsevo.store import checkpoint

    path = tmp_path / "protocol.toml"
    path.write_text(CONFIG)
    out = tmp_path / "chunk"
    argv = ["run", str(path), "--out", str(out), "--robots", "gecko,snake", "--quiet"]
    assert cli.main(argv) in (0, None)
    full, _ = results.load(out)
    assert cli.main(["seal", str(out)]) in (0, None)
    assert cli.main(["report", str(out), "--out", str(tmp_path / "before")]) in (0, None)
    assert cli.main(["seal", "--archive", str(out)]) in (0, None)
    assert not list(out.glob("state-*.npz"))
    archived, _ = results.load(out)
    pd.testing.assert_frame_equal(archived.drop(columns="params"), full.drop(columns="params"))
    kept = archived[archived["params"].notna()]
    assert len(kept) == 2 * 2 * 2  # learners x robots x repetitions: one row a run
    for learner, robot, rep in full.groupby(list(results.RUN)).groups:
        best = best_evaluation(full, robot, learner, rep)
        mine = best_evaluation(archived, robot, learner, rep)
        assert mine["evaluation"] == best["evaluation"]
        assert list(mine["params"]) == list(best["params"])
    # the report reads nothing the archive dropped: the same files, byte for byte
    assert cli.main(["report", str(out), "--out", str(tmp_path / "after")]) in (0, None)
    for name in ("report.md", "summary.json", "index.html"):
        assert filecmp.cmp(tmp_path / "before" / name, tmp_path / "after" / name, shallow=False)
    with pytest.raises(checkpoint.Archived, match="is an archive"):
        checkpoint.read(out)
    assert cli.main(argv) == 2  # resuming it is refused, with the one-line reason
    assert cli.main(["seal", "--archive", str(out)]) in (0, None)  # an archive already


def test_only_a_finished_sealed_directory_is_archived(tmp_path):
    import pytest

    from lsevo.store import checkpoint, files

    path = tmp_path / "protocol.toml"
    path.write_text(CONFIG)
    out = tmp_path / "chunk"
    assert cli.main(["run", str(path), "--out", str(out), "--robots", "gecko", "--quiet"]) in (
        0,
        None,
    )
    with pytest.raises(files.ExperimentError, match="not sealed"):
        checkpoint.archive(out)
    checkpoint.seal(out)
    section = results.read_manifest(out)
    section["config"]["experiment"]["budget"] = 31  # as if the runs had a trial left
    results.write_manifest(out, section)
    with pytest.raises(files.ExperimentError, match="not finished"):
        checkpoint.archive(out)
