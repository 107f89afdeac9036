"""Two commands writing one output at once: the second is refused in one line, naming
the first, with nothing written; once the first has ended the output is free again.

The first command is stood for by a process that holds the claim (the same function the
commands call) and waits for its stdin to close: what the test then runs meets a claim
that is held, for as long as the test needs, with no timing in it.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.commands._common import output_path
from hyst_vsc_ros.io.claims import claim_output, release_outputs

FIG3 = Path(__file__).resolve().parent.parent / "config" / "fig3.yaml"

_HOLDER = textwrap.dedent("""
    import sys
    from hyst_vsc_ros.io.claims import claim_output
    claim_output(sys.argv[1])
    print("held", flush=True)
    sys.stdin.read()  # until the test closes it
""")


class Holder:
    """Another process holding the claim of ``path`` until :meth:`release`."""

    def __init__(self, path: Path) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)
        assert self.proc.stdout.readline().strip() == "held"

    def release(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)


@pytest.fixture
def holder():
    made: list[Holder] = []

    def hold(path: Path) -> Holder:
        made.append(Holder(path))
        return made[-1]

    yield hold
    for h in made:
        h.release()


def test_an_output_another_process_writes_is_refused_naming_it(tmp_path, holder):
    out = tmp_path / "report.png"
    first = holder(out)
    with pytest.raises(FileExistsError) as err:
        output_path(out, force=True)  # --force overwrites a file, not a live writer
    assert str(err.value) == (f"{out} is being written by another command of this "
                              f"package (pid {first.proc.pid}); wait for it or choose "
                              f"another output")
    first.release()
    assert output_path(out, force=True) == out  # free once it has ended
    release_outputs()


def test_a_second_sweep_into_the_same_out_is_refused_before_it_runs(tmp_path, holder,
                                                                   capsys):
    out = tmp_path / "sweep"
    first = holder(out)
    code = cli(["sweep", str(FIG3), "-n", "2", "--duration", "0.05", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and f"(pid {first.proc.pid})" in err, err


def test_a_command_gives_its_outputs_back_when_it_ends(tmp_path, holder, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", str(FIG3), "-n", "2", "--duration", "0.05", "--out", str(out)]
    # 0.05 s runs do not settle: exit code 1 (not every run a success), outputs written
    assert cli(args) == 1 and (out / "sweep.json").exists()
    assert cli([*args, "--force"]) == 1  # the same process, one command after the other
    holder(out).release()  # another process claims it at once: nothing is held here
    capsys.readouterr()


def test_one_process_claims_a_path_once():
    path = Path("/nonexistent-dir-of-the-test/out.json")
    claim_output(path)
    claim_output(path)  # its own claim is no conflict
    release_outputs()
