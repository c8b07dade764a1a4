"""Files written whole and folders with one writer (``roller_racer.files``, issue #58, item
2): a write cut off by an error, by a full disk (a file size limit) or by SIGKILL leaves the
previous file as it was; a folder another live process holds is refused, naming it; the
lock a dead process left is taken over, with a message."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from roller_racer import files


def test_a_file_is_replaced_whole_and_an_error_leaves_the_old_one(tmp_path):
    path = tmp_path / "a" / "result.json"
    files.write_json(path, {"v": 1})
    assert json.loads(path.read_text()) == {"v": 1}
    with pytest.raises(RuntimeError, match="cut off"), files.atomic(path) as tmp:
        tmp.write_text('{"v": 2, "half')
        raise RuntimeError("cut off")
    assert json.loads(path.read_text()) == {"v": 1}
    assert sorted(p.name for p in path.parent.iterdir()) == ["result.json"]  # no temporary
    files.save(tmp_path / "x.npz", lambda p: __import__("numpy").savez(p, a=[1, 2]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "x.npz"]


#: writes the file argv[1] through files.write_text, under a file size limit of argv[2] bytes
#: (a full disk, as a writer meets it), or killing itself (SIGKILL) halfway with "kill"
_WRITER = textwrap.dedent(
    """
    import os, resource, signal, sys
    from roller_racer import files
    path, how = sys.argv[1], sys.argv[2]
    if how == "kill":
        with files.atomic(path) as tmp:
            with open(tmp, "w") as f:
                f.write("new " * 100_000)
                f.flush()
                os.kill(os.getpid(), signal.SIGKILL)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (int(how), int(how)))
    try:
        files.write_text(path, "new " * 100_000)
    except OSError as e:
        print("refused:", e.strerror)
    """
)


@pytest.mark.parametrize("how", ["4096", "kill"], ids=["full-disk", "sigkill"])
def test_a_write_cut_off_by_a_full_disk_or_a_kill_leaves_the_previous_file(tmp_path, how):
    path = tmp_path / "config.yaml"
    files.write_text(path, "old: 1\n")
    run = subprocess.run(
        [sys.executable, "-c", _WRITER, str(path), how], capture_output=True, text=True
    )
    if how == "kill":
        assert run.returncode == -signal.SIGKILL, run.stderr
    else:
        assert run.returncode == 0 and "refused: File too large" in run.stdout, run.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]
    assert path.read_text() == "old: 1\n"


def test_a_held_folder_is_refused_naming_its_holder_and_a_dead_holders_lock_is_taken(
    tmp_path, capsys
):
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from roller_racer import files\n"
            "with files.FolderLock(sys.argv[1], 'the run folder'):\n"
            "    print('held', flush=True); time.sleep(60)",
            str(folder),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        lock = json.loads((folder / files.LOCK_NAME).read_text())
        assert lock["pid"] == holder.pid
        with pytest.raises(files.FolderLocked, match=rf"in use by process {holder.pid} on "):
            with files.FolderLock(folder, "the run folder"):
                pass
        assert json.loads((folder / files.LOCK_NAME).read_text())["pid"] == holder.pid
        holder.kill()  # the holder dies without removing its lock
        holder.wait(timeout=30)
        assert (folder / files.LOCK_NAME).is_file()
        with files.FolderLock(folder, "the run folder"):
            assert json.loads((folder / files.LOCK_NAME).read_text())["pid"] == os.getpid()
            with files.FolderLock(folder):  # re-entrant in one process
                pass
            assert (folder / files.LOCK_NAME).is_file()
        assert f"its lock was left by process {holder.pid}" in capsys.readouterr().err
        assert not (folder / files.LOCK_NAME).exists()  # released
    finally:
        holder.kill()
        holder.wait(timeout=30)


def test_a_benchmark_into_a_results_folder_in_use_is_a_one_line_error(tmp_path, capsys):
    """``roller-racer benchmark`` takes its results folder before it runs anything (after
    its checks of the arguments): a
    folder another benchmark holds is exit status 2 and one line that names the holder."""
    from roller_racer.lab import cli

    results = tmp_path / "results"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        results.mkdir()
        (results / files.LOCK_NAME).write_text(
            json.dumps(
                {
                    "pid": sleeper.pid,
                    "host": __import__("socket").gethostname(),
                    "command": "roller-racer benchmark (another)",
                    "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                }
            )
        )
        argv = ["benchmark", "--algos", "ppo", "--seeds", "0", "--results", str(results)]
        assert cli.main([*argv, "--runs-dir", str(tmp_path / "runs")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert f"in use by process {sleeper.pid}" in err and "(another)" in err
        assert not (tmp_path / "runs" / "ppo").exists()  # nothing ran
    finally:
        sleeper.kill()
        sleeper.wait(timeout=30)


def test_a_training_run_into_a_folder_in_use_is_refused_before_it_trains(tmp_path, capsys):
    """``roller-racer train`` holds its run folder: a second run into a held folder is exit
    status 2, one line naming the holder, and writes nothing there."""
    from roller_racer.lab import cli

    run = tmp_path / "runs" / "r"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        run.mkdir(parents=True)
        (run / files.LOCK_NAME).write_text(
            json.dumps({"pid": sleeper.pid, "host": __import__("socket").gethostname()})
        )
        argv = ["train", "--algo", "ppo", "--runs-dir", str(tmp_path / "runs")]
        assert cli.main([*argv, "--run-name", "r", "--total-timesteps", "64"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"in use by process {sleeper.pid}" in err
        assert sorted(p.name for p in run.iterdir()) == [files.LOCK_NAME]
    finally:
        sleeper.kill()
        sleeper.wait(timeout=30)


@pytest.mark.parametrize(
    "command",
    [
        ["teacher", "--teacher-episodes", "64", "--num-envs", "32", "--student-vehicles", "30"],
        ["adaptive", "--vehicles", "30"],
    ],
    ids=lambda c: c[0],
)
def test_the_teacher_and_the_adaptive_stroke_hold_their_agents_folder(tmp_path, capsys, command):
    """``roller-racer teacher OUT`` and ``adaptive OUT`` write an agent's folder as ``train``
    writes its run folder: one held by another live process is exit status 2 and one line
    naming the holder, before anything is trained or written."""
    from roller_racer.lab import cli

    out = tmp_path / "agent"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out.mkdir()
        holder = {
            "pid": sleeper.pid,
            "host": __import__("socket").gethostname(),
            "command": f"roller-racer {command[0]} (another)",
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        (out / files.LOCK_NAME).write_text(json.dumps(holder))
        assert cli.main([command[0], str(out), *command[1:]]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert f"in use by process {sleeper.pid}" in err and "(another)" in err
        assert sorted(p.name for p in out.iterdir()) == [files.LOCK_NAME]  # nothing written
    finally:
        sleeper.kill()
        sleeper.wait(timeout=30)
