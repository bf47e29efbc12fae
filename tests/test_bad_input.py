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
