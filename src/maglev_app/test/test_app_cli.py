"""The command line: each subcommand loads only its own module, and library warnings reach the
user as one line.
"""

import logging
import subprocess
import sys

from maglev_app.cli import main as cli


def _loaded_after(argv: list[str]) -> set[str]:
    code = (
        "import sys\nfrom maglev_app.cli.main import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith(('maglev', 'numba', "
        "'zenoh', "
        "'matplotlib', 'mcap')))))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    return set(p.stdout.split())


def test_help_loads_no_subcommand_and_no_heavy_library():
    mods = _loaded_after(["--help"])
    assert not {
        m for m in mods if m.startswith(("numba", "zenoh", "matplotlib", "mcap", "maglev_cosim"))
    }
    assert "maglev_app.cli.run" not in mods


def test_a_subcommand_loads_its_own_module_only():
    mods = _loaded_after(["vehicle", "--help"])
    assert "maglev_app.cli.vehicle" in mods
    assert not mods & {"maglev_app.cli.run", "maglev_app.cli.topic", "maglev_app.cli.sweep"}


def test_every_subcommand_has_help(capsys):
    for name, _help in cli.GROUPS:
        try:
            cli.main([name, "--help"])
        except SystemExit as exc:
            assert exc.code == 0, name
        assert f"usage: maglev {name}" in capsys.readouterr().out


def test_library_warnings_become_one_line(capsys):
    cli._log_to_stderr()
    logging.getLogger("maglev_app.studies.figures").warning(
        "fig8: the rear GMU\n of some run never reached x"
    )
    err = capsys.readouterr().err
    assert err == "maglev: warning: fig8: the rear GMU of some run never reached x\n"


def test_start_method_outside_processes_mode_is_refused(tmp_path, capsys):
    rc = cli.main(
        ["run", "--mode", "direct", "--start-method", "fork", "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "--start-method is only meaningful with --mode processes" in err
    assert not (tmp_path / "o").exists()


def test_record_feed_outside_processes_mode_is_refused(tmp_path, capsys):
    out = str(tmp_path / "o")
    rc = cli.main(["run", "--mode", "single", "--record-feed", "off", "--out", out])
    err = capsys.readouterr().err
    assert rc == 2 and "--record-feed is only meaningful with --mode processes" in err
    assert not (tmp_path / "o").exists()
