"""CLI and output files: list, run (HDF5 + XDMF + summary.json), info."""

import json

import h5py

from jaxfsi.cli import main
from jaxfsi.io.hdf5 import read_frame


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "hydrostatic(" in out and "dam_break(" in out


def test_run_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "hydrostatic", "--set", "dx=0.02", "--set", "depth=0.1", "--set", "width=0.1",
                 "--t-end", "0.02", "--save-dt", "0.01", "--out", str(out), "--quiet"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] > 0 and summary["errors"] == "no errors"
    with h5py.File(out / "output.h5") as f:
        frames = sorted(f["frames"])
        assert len(frames) >= 3  # t = 0 and at least every save_dt to t_end
        assert f["frames"][frames[0]].attrs["t"] == 0.0
    frame = read_frame(out / "output.h5")
    assert frame["fluid/x"].shape[1] == 2 and frame["t"] >= 0.02 - 1e-9
    assert "Polyvertex" in (out / "output.xdmf").read_text()
    assert not (out / "output.h5.partial").exists()
    assert main(["info", str(out)]) == 0


def test_unknown_parameter_is_a_clear_error(capsys):
    assert main(["run", "hydrostatic", "--set", "depht=0.1", "--quiet"]) == 2
    assert "no parameter 'depht'" in capsys.readouterr().err


def test_run_ends_on_the_first_step_past_t_end():
    """t_end = 23.2 steps in frames of 10: the run takes 24 steps, its last frame 4 long, not a
    whole frame past t_end."""
    import numpy as np

    import jaxfsi as jf

    scene = jf.scenes.hydrostatic(dx=0.02, depth=0.1, width=0.1)
    result = jf.run(scene, t_end=23.2 * scene.dt, save_dt=10 * scene.dt, progress=False)
    assert result.summary["steps"] == 24
    np.testing.assert_allclose(result.series["t"], np.array([0, 10, 20, 24]) * scene.dt, rtol=1e-12)
    assert result.summary["errors"] == "no errors"
