"""Bad input gets one line that names the input and the fix, exit status 2, before anything is
compiled."""

import pytest

from mjxfoot import cli


@pytest.mark.parametrize("override", ["ppo.worlds=0", "ppo.worlds=-4", "sac.batch_size=0",
                                      "total_steps=0", "env.substeps=-1"])
def test_a_count_below_one_is_refused_with_its_default(override, tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert cli.main(["train", "--preset", "tiny", "--set", override,
                     "--run-dir", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    key = override.split("=")[0]
    assert len(err) == 1 and f"{override}: must be a whole number of at least 1" in err[0]
    assert f"e.g. {key}=" in err[0]
    assert not run_dir.exists()  # refused before the run folder or a model is made


@pytest.mark.parametrize("where", ["under_a_file", "proc"])
def test_a_run_dir_that_cannot_be_written_is_one_line(where, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    run_dir = blocker / "run" if where == "under_a_file" else "/proc/mjxfoot-test/run"
    assert cli.main(["train", "--preset", "tiny", "--run-dir", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--run-dir {run_dir}: cannot write there" in err[0], err


def test_a_clip_given_as_a_policy_says_what_it_is(capsys):
    assert cli.main(["eval", "--policy", "models/clips/opensim_walk_cycle.npz"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a reference clip, not a policy export" in err[0]
