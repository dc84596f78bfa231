"""A corpus of malformed inputs across all CLIs: each is refused with exit status 2, one or two
lines on stderr naming the problem, no traceback, nothing on stdout and nothing written.

The CLIs run in child processes forked by ``tests/cli_server.py`` (a subprocess with PYTHONPATH set
to this tree) so that torch, BoTorch and MuJoCo are imported once, not once per case; a sample of
the cases is also run with a plain ``python -m`` to show that both give the same answer.
"""

from __future__ import annotations

import json
import os
import random
import re
import shlex
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SERVER = Path(__file__).resolve().parent / "cli_server.py"
PRELOAD = ("tuning.campaign.loop", "tuning.paper.evaluate", "mjswarm.mission", "mjswarm.scenario")
ENV = {**os.environ, "PYTHONPATH": str(REPO), "RAY_USAGE_STATS_ENABLED": "0"}

GOOD = "drones:\n  - {start: [0, 0, 1.5], goal: [2, 0, 1.5]}\n"
THETA = "{m: 3, T: 1.0, delta_opt: 0.05}"
BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)
TEXT_INPUTS = {
    "good.yaml": GOOD,
    "good_params.yaml": f"params: {THETA}\n",
    "empty.yaml": "",
    "comments.yaml": "# only a comment\n\n",
    "pyobject.yaml": "drones: !!python/object/apply:os.system ['touch pwned']\n",
    "binary_tag_params.yaml": "params: !!binary aGVsbG8=\n",
    "custom_tag.yaml": "drones: !drone [1, 2]\n",
    "bomb.yaml": GOOD + BOMB,
    "deep.yaml": "drones: " + "[" * 5000 + "]" * 5000 + "\n",
    "nested.yaml": "drones: " + "[" * 100 + "]" * 100 + "\n",
    "hugeint_params.yaml": "params: {m: " + "9" * 5000 + ", T: 1.0, delta_opt: 0.05}\n",
    "nan.yaml": "drones:\n  - {start: [0, .nan, 1.5], goal: [2, 0, 1.5]}\n",
    "inf_params.yaml": "params: {m: 3, T: .inf, delta_opt: 0.05}\n",
    "dup.yaml": GOOD + "drones: []\n",
    "multi.yaml": GOOD + "---\n" + GOOD,
    "malformed.yaml": "drones: [\n",
    "list_params.yaml": "- 1\n- 2\n",
    "unknown_field.yaml": GOOD + "colour: red\n",
    "wrong_type.yaml": "drones:\n  - {start: here, goal: [2, 0, 1.5]}\n",
    "word_params.yaml": "params: {m: three, T: 1.0, delta_opt: 0.05}\n",
    "m9_params.yaml": "params: {m: 9, T: 1.0, delta_opt: 0.05}\n",
    "t5_params.yaml": "params: {m: 3, T: 5.0, delta_opt: 0.05}\n",
    "missing_theta_params.yaml": "params: {m: 3, T: 1.0}\n",
    "neg_delta.yaml": GOOD + "params: {m: 3, T: 1.0, delta_opt: -0.1}\n",
    "per_task7_params.yaml": f"per_task:\n  7: {THETA}\n",
    "params_file_binary.yaml": GOOD + "params_file: binary.yaml\n",
    "bad_sim.yaml": GOOD + "simulation: {seed: -3}\n",
    "zero_workers.yaml": GOOD + "simulation: {workers: 0}\n",
    "word_workers.yaml": GOOD + "simulation: {workers: two}\n",
    "profile_bomb.yaml": GOOD + "simulation: {compute_profile: bomb.yaml}\n",
    "text.db": "this is not a database\n",
}


def _sqlite(path: Path, *statements: str) -> None:
    db = sqlite3.connect(path)
    for s in statements:
        db.execute(s)
    db.commit()
    db.close()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("in")
    for name, text in TEXT_INPUTS.items():
        (d / name).write_text(text)
    rng = random.Random(13)
    (d / "binary.yaml").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00" + rng.randbytes(512))
    (d / "latin1.yaml").write_bytes(("name: café\n" + GOOD).encode("latin-1"))
    (d / "utf16.yaml").write_bytes(GOOD.encode("utf-16"))
    (d / "big.yaml").write_bytes(GOOD.encode() + b"#" * (1 << 20) + b"\n")
    (d / "random.db").write_bytes(rng.randbytes(4096))
    (d / "truncated.db").write_bytes(b"SQLite format 3\x00" + b"\xff" * 84)
    _sqlite(d / "foreign.db", "CREATE TABLE songs (title TEXT)")
    _sqlite(d / "oldschema.db", "CREATE TABLE studies (name TEXT PRIMARY KEY, approach TEXT)")
    _sqlite(d / "future.db", "CREATE TABLE studies (name TEXT)", "PRAGMA user_version = 99")
    os.mkfifo(d / "fifo.yaml")
    (d / "dangling.yaml").symlink_to(d / "nowhere.yaml")
    return d


@pytest.fixture(scope="module")
def cli():
    """``run(module, args, cwd) -> {"status", "stdout", "stderr"}`` through the fork server."""
    proc = subprocess.Popen(
        [sys.executable, str(SERVER), *PRELOAD],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=ENV,
        cwd=REPO,
    )
    assert json.loads(proc.stdout.readline()) == {"ready": True}

    def run(module: str, args: list[str], cwd: Path) -> dict:
        request = {"module": module, "argv": args, "cwd": str(cwd)}
        proc.stdin.write(json.dumps(request) + "\n")
        proc.stdin.flush()
        return json.loads(proc.stdout.readline())

    yield run
    proc.stdin.close()
    proc.wait(timeout=60)


PLAY = "mjswarm.play"
SCEN = "mjswarm.scenario"
AVG = "tuning.average"
SINGLE = "tuning.single"
EVAL = "tuning.evaluate"
EXPORT = "mjswarm.export"
RUN = "--deterministic 1 --no-record"
STUDY = "--study s --objective synthetic --iterations 0 --init-per-task 1 --tasks 0 --rank 1 " + (
    "--executor inprocess --quiet"
)
CAMPAIGN = STUDY + " --storage s.db"
EVALUATE = "--sizes 2 --scenarios 1 --trials 1 --deterministic 1 --quiet --out ev"
EVAL_GOOD = f"--params a=IN/good_params.yaml {EVALUATE}"
NOWHERE = "/proc/mjswarm-nowhere"  # a folder no one can make, root included (Linux)

# (id, module, arguments with IN = the inputs folder, a needle the error must contain).
# The working folder of every case holds a file "afile" and an empty folder "adir".
CASES = [
    # -- input files: what can be wrong with the bytes
    ("binary scenario", PLAY, f"IN/binary.yaml {RUN}", "binary"),
    ("latin-1 scenario", SCEN, "check IN/latin1.yaml", "not UTF-8"),
    ("UTF-16 scenario", PLAY, f"IN/utf16.yaml {RUN}", "binary"),
    ("empty scenario", PLAY, f"IN/empty.yaml {RUN}", "empty"),
    ("comments-only scenario", SCEN, "check IN/comments.yaml", "no content"),
    ("oversized scenario", PLAY, f"IN/big.yaml {RUN}", "larger than"),
    ("folder as scenario", PLAY, f"IN {RUN}", "folder"),
    ("missing scenario", SCEN, "check IN/absent.yaml", "No such file"),
    ("dangling symlink scenario", PLAY, f"IN/dangling.yaml {RUN}", "No such file"),
    ("FIFO as scenario", PLAY, f"IN/fifo.yaml {RUN}", "not a regular file"),
    ("/dev/zero as parameter file", PLAY, f"IN/good.yaml --params /dev/zero {RUN}", "regular"),
    ("folder as parameter file", EVAL, f"--params a=IN {EVALUATE}", "folder"),
    ("binary params_file in scenario", PLAY, f"IN/params_file_binary.yaml {RUN}", "binary"),
    # -- YAML: tags, aliases, structure
    ("python/object tag", PLAY, f"IN/pyobject.yaml {RUN}", "python/object"),
    ("binary tag in parameters", EVAL, f"--params a=IN/binary_tag_params.yaml {EVALUATE}", "tag"),
    ("custom tag", SCEN, "check IN/custom_tag.yaml", "'!drone' is not allowed"),
    ("alias bomb", PLAY, f"IN/bomb.yaml {RUN}", "alias"),
    ("5000-deep nesting", SCEN, "check IN/deep.yaml", "nested"),
    ("100-deep nesting", PLAY, f"IN/nested.yaml {RUN}", "nested more than"),
    ("duplicate key", SCEN, "check IN/dup.yaml", "duplicate key 'drones'"),
    ("two documents", PLAY, f"IN/multi.yaml {RUN}", "single document"),
    ("malformed YAML", EVAL, f"--params a=IN/malformed.yaml {EVALUATE}", "malformed YAML"),
    ("list as parameter file", PLAY, f"IN/good.yaml --params IN/list_params.yaml {RUN}", "mapping"),
    # -- numbers and fields
    ("NaN coordinate", SCEN, "check IN/nan.yaml", "start[1]: expected a finite number"),
    ("infinite T", EVAL, f"--params a=IN/inf_params.yaml {EVALUATE}", "params.T"),
    ("5000-digit m", PLAY, f"IN/good.yaml --params IN/hugeint_params.yaml {RUN}", "too long"),
    ("unknown scenario field", PLAY, f"IN/unknown_field.yaml {RUN}", "colour"),
    ("string as start", SCEN, "check IN/wrong_type.yaml", "drones[0].start"),
    ("word as m", EVAL, f"--params a=IN/word_params.yaml {EVALUATE}", "params.m"),
    ("m out of domain", PLAY, f"IN/good.yaml --params IN/m9_params.yaml {RUN}", "2..7"),
    ("T out of domain", EVAL, f"--params a=IN/t5_params.yaml {EVALUATE}", "[0.3, 2.0]"),
    ("delta_opt < 0", SCEN, "check IN/neg_delta.yaml", "delta_opt"),
    (
        "missing delta_opt",
        PLAY,
        f"IN/good.yaml --params IN/missing_theta_params.yaml {RUN}",
        "delta",
    ),  # fmt: skip
    ("per_task key 7", EVAL, f"--params a=IN/per_task7_params.yaml {EVALUATE}", "0..5"),
    ("negative scenario seed", PLAY, f"IN/bad_sim.yaml {RUN}", "seed"),
    ("no planning workers", PLAY, f"IN/zero_workers.yaml {RUN}", "simulation.workers"),
    ("word as planning workers", SCEN, "check IN/word_workers.yaml", "simulation.workers"),
    ("play --workers 0", PLAY, f"IN/good.yaml --workers 0 {RUN}", "--workers"),
    # -- compute profiles (flag and scenario field)
    (
        "binary compute profile",
        PLAY,
        f"IN/good.yaml --compute-profile IN/binary.yaml {RUN}",
        "binary",
    ),  # fmt: skip
    (
        "python tag in compute profile",
        PLAY,
        f"IN/good.yaml --compute-profile IN/pyobject.yaml {RUN}",
        "python/object",
    ),  # fmt: skip
    ("unknown compute profile", PLAY, f"IN/good.yaml --compute-profile nosuch {RUN}", "nosuch"),
    ("alias bomb as scenario's profile", SCEN, "check IN/profile_bomb.yaml", "alias"),
    # -- flags
    ("unknown flag", PLAY, f"IN/good.yaml --frobnicate {RUN}", "--frobnicate"),
    ("scenario and --circle", PLAY, f"IN/good.yaml --circle 3 {RUN}", "exactly one"),
    ("--circle 0", PLAY, f"--circle 0 {RUN}", "--circle"),
    ("--seed -1", PLAY, f"IN/good.yaml --seed -1 {RUN}", "--seed"),
    ("--wall-limit nan", PLAY, f"IN/good.yaml --wall-limit nan {RUN}", "--wall-limit"),
    ("--compute-scale inf", PLAY, f"IN/good.yaml --compute-scale inf {RUN}", "--compute-scale"),
    ("--deterministic word", PLAY, "IN/good.yaml --deterministic many --no-record", "invalid int"),
    ("circle radius < 0", SCEN, "circle 3 --radius -1", "radius"),
    ("--rank 0", AVG, f"{CAMPAIGN} --rank 0", "--rank"),
    ("--tasks 0,9", AVG, f"{CAMPAIGN} --tasks 0,9", "--tasks"),
    ("--workers 0", AVG, f"{CAMPAIGN} --workers 0", "--workers"),
    ("--penalty inf", AVG, f"{CAMPAIGN} --penalty inf", "--penalty"),
    ("--objective unknown", AVG, f"{CAMPAIGN} --objective nosuch.module:f", "objective"),
    ("--address without ray", AVG, f"{CAMPAIGN} --address 10.0.0.1:6379", "--address"),
    ("--beta-scale nan", SINGLE, f"{CAMPAIGN} --beta-scale nan", "--beta-scale"),
    ("--init-per-task 0", SINGLE, f"{CAMPAIGN} --init-per-task 0", "--init-per-task"),
    ("--study empty", SINGLE, "--study '' --storage s.db --objective synthetic", "--study"),
    ("unknown campaign flag", AVG, "--bogus", "--bogus"),
    ("--sizes 0", EVAL, f"{EVAL_GOOD} --sizes 0", "--sizes"),
    ("--trials 1000", EVAL, f"{EVAL_GOOD} --trials 1000", "--trials"),
    ("--params without =", EVAL, f"--params IN/good_params.yaml {EVALUATE}", "NAME=FILE"),
    ("--wall-limit -1", EVAL, f"{EVAL_GOOD} --wall-limit -1", "--wall-limit"),
    # -- study databases
    ("text file as study", AVG, f"{STUDY} --storage IN/text.db", "not an SQLite database"),
    ("random bytes as study", SINGLE, f"{STUDY} --storage IN/random.db", "not an SQLite database"),
    ("truncated SQLite study", AVG, f"{STUDY} --storage IN/truncated.db", "SQLite"),
    ("SQLite of another program", AVG, f"{STUDY} --storage IN/foreign.db", "another program"),
    ("incompatible study schema", SINGLE, f"{STUDY} --storage IN/oldschema.db", "incompatible"),
    ("future study schema", AVG, f"{STUDY} --storage IN/future.db", "schema version 99"),
    ("folder as study", AVG, f"{STUDY} --storage adir", "folder"),
    # -- outputs that cannot be written
    ("--record under a file", PLAY, "IN/good.yaml --deterministic 1 --record afile/x.rrd", "afile"),
    ("--record is a folder", PLAY, "IN/good.yaml --deterministic 1 --record adir", "folder"),
    ("--record over the scenario", PLAY, "IN/good.yaml --record IN/good.yaml", "input file"),
    ("--storage under a file", AVG, f"{STUDY} --storage afile/s.db", "not a folder"),
    ("--out under a file", AVG, f"{CAMPAIGN} --out afile/p.yaml", "not a folder"),
    ("--out equal to --storage", SINGLE, f"{CAMPAIGN} --out s.db", "same file"),
    ("--record-dir is a file", SINGLE, f"{CAMPAIGN} --record-dir afile", "not a folder"),
    (
        "evaluation --out is a file",
        EVAL,
        "--params a=IN/good_params.yaml --sizes 2 --out afile",
        "not a folder",
    ),  # fmt: skip
    (
        "evaluation --record-dir under a file",
        EVAL,
        f"{EVAL_GOOD} --record-dir afile/rec",
        "not a folder",
    ),  # fmt: skip
    ("scenario -o is a folder", SCEN, "circle 3 -o adir", "folder"),
    # -- outputs under a folder that cannot be made, whatever the permission bits say (as root,
    #    every folder looks writable; /proc takes no new folder): refused before anything flies
    ("--record where no folder can be made", PLAY, "IN/good.yaml --deterministic 1 --record "
     f"{NOWHERE}/x.rrd", "cannot create the folder"),
    ("--storage where no folder can be made", AVG, f"{STUDY} --storage {NOWHERE}/s.db",
     "cannot create the folder"),
    ("--record-dir where no folder can be made", SINGLE, f"{CAMPAIGN} --record-dir {NOWHERE}/r",
     "cannot create the folder"),
    ("evaluation --out where no folder can be made", EVAL, f"{EVAL_GOOD} --out {NOWHERE}/ev",
     "cannot create the folder"),
    ("bundled scenario name unknown", PLAY, f"nosuchscenario {RUN}", "bundled: circle12"),
    ("bundled environment name unknown", PLAY, f"task0 --environment nosuchenv {RUN}",
     "no bundled one"),
    ("export: binary scenario", EXPORT, "IN/binary.yaml", "binary"),
    ("export: bundled name unknown", EXPORT, "nosuchscenario", "bundled: circle12"),
    ("export: --bound 0", EXPORT, "task1 --bound 0", "--bound"),
    ("export: --out is a file", EXPORT, "task1 --out afile", "not a folder"),
    ("export: --out where no folder can be made", EXPORT, f"task1 --out {NOWHERE}/x", "--out"),
]  # fmt: skip


def _snapshot(*folders: Path) -> dict[str, tuple]:
    """Every path below ``folders`` with its type, size and modification time."""
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            st = p.lstat()
            out[str(p)] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out


def _workdir(tmp_path: Path) -> Path:
    (tmp_path / "afile").write_text("a regular file\n")
    (tmp_path / "adir").mkdir()
    return tmp_path


def _args(text: str, inputs: Path) -> list[str]:
    return [a.replace("IN", str(inputs), 1) if a.startswith(("IN", "a=IN")) else a
            for a in shlex.split(text)]  # fmt: skip


def test_corpus_has_at_least_40_cases_over_every_cli() -> None:
    assert len(CASES) >= 40
    assert len({c[0] for c in CASES}) == len(CASES)
    assert {c[1] for c in CASES} == {PLAY, SCEN, AVG, SINGLE, EVAL, EXPORT}


@pytest.mark.parametrize(("case", "module", "args", "needle"), CASES, ids=[c[0] for c in CASES])
def test_malformed_input_is_refused_with_one_line_and_exit_2(
    cli, inputs: Path, tmp_path: Path, case: str, module: str, args: str, needle: str
) -> None:
    cwd = _workdir(tmp_path)
    before = _snapshot(cwd, inputs)
    out = cli(module, _args(args, inputs), cwd)
    lines = out["stderr"].strip().splitlines()
    assert out["status"] == 2, out
    assert "Traceback" not in out["stderr"], out["stderr"]
    assert 1 <= len(lines) <= 2, out["stderr"]
    assert "error:" in lines[-1] and needle in out["stderr"], out["stderr"]
    assert out["stdout"] == ""
    assert _snapshot(cwd, inputs) == before, "something was written"


SAMPLE = ["binary scenario", "latin-1 scenario", "T out of domain", "text file as study",
          "--init-per-task 0"]  # fmt: skip


@pytest.mark.parametrize("case", SAMPLE)
def test_plain_python_m_gives_the_same_answer_as_the_fork_server(
    cli, inputs: Path, tmp_path: Path, case: str
) -> None:
    _, module, args, _ = next(c for c in CASES if c[0] == case)
    cwd = _workdir(tmp_path)
    argv = _args(args, inputs)
    plain = subprocess.run(
        [sys.executable, "-m", module, *argv], cwd=cwd, env=ENV, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    served = cli(module, argv, cwd)
    assert (plain.returncode, plain.stdout, plain.stderr) == (
        served["status"],
        served["stdout"],
        served["stderr"],
    )


def test_the_fork_server_reports_a_crash_as_a_traceback(cli, tmp_path: Path) -> None:
    crash = cli("base64", ["no-such-file"], tmp_path)  # an uncaught FileNotFoundError
    assert crash["status"] == 1 and "Traceback" in crash["stderr"]
    assert "FileNotFoundError" in crash["stderr"]


@pytest.mark.parametrize("module", [AVG, SINGLE, EVAL, PLAY, EXPORT, "tuning.benchmark"])
def test_help_names_each_default_once(cli, tmp_path: Path, module: str) -> None:
    out = cli(module, ["--help"], tmp_path)
    assert out["status"] == 0, out["stderr"]
    assert "(default: None)" not in out["stdout"]
    options = re.split(r"\n  (?=-)", out["stdout"])
    for block in options:
        assert block.count("(default") <= 1, block


# Bad input to the tuning commands is refused before torch is imported (2-5 s saved per error).
TORCH_FREE = [
    (AVG, "--bogus"),
    (AVG, f"{CAMPAIGN} --rank 0"),
    (AVG, f"{STUDY} --storage {NOWHERE}/s.db"),
    (SINGLE, f"{CAMPAIGN} --init-per-task 0"),
    ("tuning.random", "--workers 0"),
    (EVAL, f"{EVAL_GOOD} --sizes 0"),
    ("tuning.reproduce", "--bogus"),
    (AVG, "--optuna file.db"),
    ("tuning.reproduce", "--optuna sqlite:///m.db --no-optuna"),
    ("tuning.export", "missing.db"),
    (AVG, f"{CAMPAIGN} --objective table:missing.db"),
    (AVG, f"{CAMPAIGN} --objective table:IN/binary.yaml"),
    ("tuning.benchmark", "--table missing.db --out bm"),
    ("tuning.table", "build --out t.db --compute-profile desktop --n-T 1"),
    ("tuning.table", "show IN/binary.yaml"),
]
_RUN_AS_MAIN = """
import json, runpy, sys
module, argv = sys.argv[1], sys.argv[2:]
sys.argv = [module, *argv]
try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
    status = 0
except SystemExit as exc:
    status = exc.code
print(json.dumps({"status": status, "torch": "torch" in sys.modules}))
"""


@pytest.mark.parametrize(("module", "args"), TORCH_FREE, ids=[f"{m} {a}" for m, a in TORCH_FREE])
def test_bad_input_to_the_tuning_commands_is_refused_before_torch_is_imported(
    inputs: Path, tmp_path: Path, module: str, args: str
) -> None:
    out = subprocess.run(
        [sys.executable, "-c", _RUN_AS_MAIN, module, *_args(args, inputs)], cwd=_workdir(tmp_path),
        env=ENV, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == {"status": 2, "torch": False}, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "error:" in out.stderr
