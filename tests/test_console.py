"""The console script's thread default (wrenchcal.console)."""

from __future__ import annotations

import os
import subprocess
import sys

from wrenchcal.console import THREAD_VARIABLES, single_thread_default


def test_every_thread_variable_is_set_to_one_when_none_is_set() -> None:
    environ = {"PATH": "/bin"}
    assert single_thread_default(environ) is True
    assert {name: environ[name] for name in THREAD_VARIABLES} == dict.fromkeys(THREAD_VARIABLES, "1")
    assert environ["PATH"] == "/bin"


def test_a_users_setting_is_kept_untouched() -> None:
    for name in THREAD_VARIABLES:
        environ = {name: "4"}
        assert single_thread_default(environ) is False
        assert environ == {name: "4"}


def test_the_console_script_sets_the_default_before_numpy_and_runs_the_cli() -> None:
    code = (
        "import os, sys\n"
        "from wrenchcal.console import main\n"
        "print('numpy loaded by the import:', 'numpy' in sys.modules)\n"
        "sys.argv = ['wrenchcal', '--version']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "print('numpy loaded after the default:', os.environ['OPENBLAS_NUM_THREADS'])\n"
    )
    environ = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environ, check=True).stdout
    assert "numpy loaded by the import: False" in out
    assert "wrenchcal, version" in out
    assert "numpy loaded after the default: 1" in out


def test_ctrl_c_while_the_command_line_loads_is_one_line_and_status_130() -> None:
    """A KeyboardInterrupt raised by the import of wrenchcal.cli (as a Ctrl-C while numpy loads would be)."""
    script = (
        "import sys\n"
        "class Interrupt:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'wrenchcal.cli':\n"
        "            raise KeyboardInterrupt\n"
        "sys.meta_path.insert(0, Interrupt())\n"
        "from wrenchcal.console import main\n"
        "sys.exit(main())\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 130
    assert done.stderr == "wrenchcal: interrupted\n"
    assert done.stdout == ""
