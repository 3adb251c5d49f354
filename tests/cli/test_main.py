import subprocess
import sys

import numpy as np
from click.testing import CliRunner

from mocagen import __version__
from mocagen.cli import SUBCOMMANDS, cli, main


def test_version_and_help_list_every_subcommand():
    r = CliRunner().invoke(cli, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    r = CliRunner().invoke(cli, ["--help"])
    assert r.exit_code == 0
    for name in SUBCOMMANDS:
        assert name in r.output


def test_import_pulls_in_no_gl_torch_or_ufbx():
    code = "import sys, mocagen, mocagen.cli; print(sorted(m for m in ('OpenGL', 'torch', 'ufbx', 'anny') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_user_error_is_one_line_and_nonzero(tmp_path, capsys):
    bad = tmp_path / "bank.csv"
    bad.write_text("id,beta_0\nx,1\n")
    try:
        main(["shapes", "show", str(bad)])
    except SystemExit as exc:
        assert exc.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "bank.csv:1: expected 50 beta_k columns, found 1" in err[0]


def test_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "bank.csv"
    bad.write_text("id,beta_0\nx,1\n")
    r = subprocess.run([sys.executable, "-m", "mocagen", "--debug", "shapes", "show", str(bad)], capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" in r.stderr and "InputFileError" in r.stderr


def test_template_check_and_show(template, tmp_path):
    from mocagen.body.template import default_template_path

    r = CliRunner().invoke(cli, ["template", "check", str(default_template_path()), "--n-heldout", "0", "--json"])
    assert r.exit_code == 0, r.output
    import json

    report = json.loads(r.output)
    assert report["ok"] and len(report["checks"]) >= 15
    png = tmp_path / "t.png"
    r = CliRunner().invoke(cli, ["template", "show", "--out", str(png)])
    assert r.exit_code == 0, r.output
    import cv2

    img = cv2.imread(str(png))
    assert img.shape[0] > 500 and img.shape[1] > 500
    assert (img < 250).any(axis=2).mean() > 0.2  # a picture, not a blank page
    odd = tmp_path / "atlas.noext"  # a PNG whatever the name says
    r = CliRunner().invoke(cli, ["template", "show", "--out", str(odd)])
    assert r.exit_code == 0, r.output
    assert odd.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and odd.stat().st_size == png.stat().st_size
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 24  # at least the 24 part colours


def test_a_path_the_system_refuses_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("")
    r = subprocess.run([sys.executable, "-m", "mocagen", "motions", "synth", "--out", str(tmp_path / "afile" / "x")],
                       capture_output=True, text=True)  # fmt: skip
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1, r.stderr
    assert err[0].startswith(f"error: {tmp_path / 'afile'}") and "directory" in err[0].lower(), err


def test_a_nan_option_is_refused():
    r = subprocess.run([sys.executable, "-m", "mocagen", "match", "x.png", "--tau", "nan"], capture_output=True, text=True)
    assert r.returncode == 2 and "'--tau': expected a finite number in 0.01<=x<=0.1, found 'nan'" in r.stderr


def test_shapes_sample_writes_a_bank_that_shapes_show_reads(template, tmp_path):
    r = CliRunner().invoke(cli, ["shapes", "sample", "--n", "5", "--out", str(tmp_path / "bank.txt")])
    assert r.exit_code == 2 and "--out: expected a bank file name ending .npz or .csv, found 'bank.txt'" in r.output
    assert not (tmp_path / "bank.txt").exists()
    r = CliRunner().invoke(cli, ["shapes", "sample", "--n", "5", "--out", str(tmp_path / "bank.csv")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["shapes", "show", str(tmp_path / "bank.csv")])
    assert r.exit_code == 0 and "5" in r.output, r.output


def test_usage_errors_are_one_line_naming_the_command(tmp_path):
    """click's own refusals (a bad option value, an unknown option, a missing argument) are one
    line naming the command, the option and the value, exit 2."""
    cases = ((["preview", str(tmp_path), "--n", "0"], "error: mocagen preview: Invalid value for '--n': 0 is not in the range 1<=x<=4096."),
             (["train", "--stps", "3"], "error: mocagen train: No such option '--stps'. Did you mean '--set'?"),
             (["predict"], "error: mocagen predict: Missing argument 'CKPT'."),
             (["bench", "predict", "x.pt", "--cut", "nan"], "error: mocagen bench predict: Invalid value for '--cut':"))  # fmt: skip
    for args, start in cases:
        r = subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith(start), (args, r.stderr)
        assert r.stderr.rstrip().endswith(f"(see '{start.split(': ')[1]} --help')") and not r.stdout, r.stderr


def test_a_fifo_given_as_an_input_file_is_one_line(tmp_path):
    """Opening a FIFO to read waits for a writer: every file argument refuses one (and a
    device or socket) at once, naming it, exit 2."""
    import os

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    real = tmp_path / "real.pt"
    real.write_bytes(b"x")
    f = str(fifo)
    cases = ((["predict", f, str(real), "--out", str(tmp_path / "o")], "CKPT"),
             (["predict", str(real), f, "--out", str(tmp_path / "o")], "INPUTS..."),
             (["predict", str(real), str(real), "--image", f, "--out", str(tmp_path / "o")], "--image"),
             (["evaluate", f], "TARGET"), (["match", f], "IMAGES..."), (["train", f], "CONFIG"),
             (["preview", f], "OUT|RECIPE"), (["template", "check", f], "[FILE]"),
             (["shapes", "show", f], "BANK_PATH"))  # fmt: skip
    for args, name in cases:
        r = subprocess.run([sys.executable, "-m", "mocagen", *args], capture_output=True, text=True, timeout=120)
        want = f"Invalid value for '{name}': '{f}': expected a regular file, found a FIFO (named pipe)"
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and want in r.stderr, (args, r.stderr)
    r = subprocess.run([sys.executable, "-m", "mocagen", "build", f], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr == f"error: {f}: expected a recipe file, found a FIFO (named pipe)\n", r.stderr
