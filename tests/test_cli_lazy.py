"""The CLI imports a command's module only when that command is run or listed."""

import subprocess
import sys

from click.testing import CliRunner

from armdb.cli import main
from armdb.commands import MODULES


def test_help_lists_every_command():
    out = CliRunner().invoke(main, ["--help"]).output
    listed = {line.split()[0] for line in out.split("Commands:")[1].splitlines() if line.strip()}
    assert listed == set(MODULES)
    for name in MODULES:
        assert main.get_command(None, name).name == name


def test_query_help_does_not_import_the_simulator():
    code = ("import sys; from armdb.cli import main\n"
            "try:\n    main(['query', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m in ('mujoco', 'armdb.verify.sim', 'armdb.commands.verify',"
            " 'armdb.commands.query')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "['armdb.commands.query']"
