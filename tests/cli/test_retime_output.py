"""check --retime -o OUT refuses an output it cannot write before the pre-flight check and the search."""

import pytest

from planquad.cli import main


@pytest.mark.parametrize("force", [True, False])
def test_retime_to_a_folder_is_refused_before_the_search(tmp_path, capsys, monkeypatch, force):
    import planquad.experiments.retiming as retiming
    import planquad.experiments.run as run

    def never(*args, **kwargs):
        raise AssertionError("the search ran before the output was refused")

    monkeypatch.setattr(retiming, "retime", never)
    monkeypatch.setattr(run, "check", never)
    (tmp_path / "s.yaml").write_text("duration: 1.0\ntrajectory: {type: circle, radius: 1.0, period: 1.0}\n")
    (tmp_path / "out").mkdir()
    args = ["check", str(tmp_path / "s.yaml"), "--retime", "-o", str(tmp_path / "out")] + (["--force"] * force)
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and str(tmp_path / "out") in err
    assert ("not a regular file" if force else "exists") in err
    assert main(["check", str(tmp_path / "s.yaml"), "--retime", "-o", str(tmp_path / "no" / "r.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
