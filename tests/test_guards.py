"""Bad values caught where they enter, in one line naming the flag, file or key (issue 15):
limits that must stay apart, a sample size past the campaign cap, a speed that underflows."""

from __future__ import annotations

import pytest

from hera_sym.cli.main import main
from hera_sym.control.parameters import load_controller
from hera_sym.core.errors import DataError
from hera_sym.model.data import DEFAULT_DATASET


@pytest.mark.parametrize("body, words", [
    ('theta_c_min = { value = 0.0, unit = "rad" }\ntheta_c_max = { value = 0.0, unit = "rad" }',
     ("theta_c_max must exceed theta_c_min", "angle_width")),
    ('theta_c_min = { value = 0.0, unit = "deg" }\ntheta_c_max = { value = 0.5, unit = "deg" }',
     ("by at least 4 angle_width",)),
    ('descent_rate_min = { value = 12.0, unit = "m/s" }', ("descent_rate_max must exceed",)),
])
def test_limits_that_must_stay_apart(tmp_path, body, words):
    path = tmp_path / "c.toml"
    path.write_text(body + "\n")
    with pytest.raises(DataError) as err:
        load_controller(DEFAULT_DATASET, path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and all(w in msg for w in words), msg


def test_the_shipped_controller_passes():
    assert len(load_controller(DEFAULT_DATASET)) > 20


def test_runs_flag_is_capped_like_the_campaign_file(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["mc", "--runs", "1000000000"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--runs" in err[0] and "1000000" in err[0]


def test_a_speed_that_underflows_is_one_line_and_no_warning(capsys):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning would fail the test
        assert main(["trim", "--speed", "1e-300", "--altitude", "3000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stall: 1e-300 m/s" in err[0]


def test_a_reader_that_leaves_early_gets_no_traceback():
    """``hera-sym trim --json | head -0``: the pipe is closed before the command prints (it
    has to import and trim first); exit 141, nothing on stderr."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "hera_sym", "trim", "--speed", "100",
                             "--altitude", "3000", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything was written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and "Traceback" not in err and err == ""
