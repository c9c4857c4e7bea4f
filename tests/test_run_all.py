"""treadwear-run's step runner: side-by-side steps, failures, per-step CPU seconds."""

from __future__ import annotations

import json
import sys

import pytest

from learn.apps import run_all


def _py(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_a_failed_step_is_named_after_the_others_have_finished(tmp_path):
    done = tmp_path / "done"
    steps = [(_py("import sys; sys.exit(3)"), "bad"),
             (_py(f"import time, pathlib; time.sleep(0.3); pathlib.Path({str(done)!r}).write_text('x')"), "good")]
    with pytest.raises(SystemExit, match="steps failed: bad$"):
        run_all._run_side_by_side(steps)
    assert done.read_text() == "x"  # the step beside the failure ran to its end


def test_the_steps_environment_and_cpu_seconds(tmp_path):
    out = tmp_path / "threads"
    burn = (f"import os, pathlib; pathlib.Path({str(out)!r}).write_text(os.environ['OMP_NUM_THREADS']); "
            "sum(range(10**7))")
    run_all.TIMINGS.clear()
    run_all._run_side_by_side([(_py(burn), "burn")], env=run_all.ONE_THREAD)
    assert out.read_text() == "1"
    (step, wall, cpu), = run_all.TIMINGS
    assert step == "burn" and cpu > 0.05 and wall > 0  # the child's own CPU time, not the parent's


def test_a_step_waits_for_the_steps_it_needs_and_is_skipped_after_their_failure(tmp_path):
    log = tmp_path / "log"

    def note(word, delay=0.0, code=0):
        return _py(f"import time, sys; time.sleep({delay}); open({str(log)!r}, 'a').write({word!r} + ' '); "
                   f"sys.exit({code})")

    steps = [run_all.Step(note("data", 0.4), "data"),
             run_all.Step(note("model"), "model", after=("data",)),
             run_all.Step(note("other"), "other")]
    run_all._run_steps(steps)
    # "model" is listed before "other" but cannot start before "data" has ended: "other" takes the free slot
    assert log.read_text().split() == ["other", "data", "model"]
    log.write_text("")
    broken = [run_all.Step(note("data", code=2), "data"), run_all.Step(note("model"), "model", after=("data",)),
              run_all.Step(note("other", 0.2), "other")]
    with pytest.raises(SystemExit, match="steps failed: data, model$"):
        run_all._run_steps(broken)
    assert sorted(log.read_text().split()) == ["data", "other"]  # the dependent step never ran


def test_a_step_that_takes_every_slot_runs_alone_and_keeps_its_place(tmp_path):
    log = tmp_path / "log"

    def note(word, delay=0.0):
        return _py(f"import time; open({str(log)!r}, 'a').write('start-{word} '); time.sleep({delay}); "
                   f"open({str(log)!r}, 'a').write('end-{word} ')")

    run_all._run_steps([run_all.Step(note("wide", 0.3), "wide", slots=2), run_all.Step(note("a"), "a"),
                        run_all.Step(note("b"), "b")])
    assert log.read_text().split()[:2] == ["start-wide", "end-wide"]  # nothing beside it
    log.write_text("")
    run_all._run_steps([run_all.Step(note("a", 0.3), "a"), run_all.Step(note("wide"), "wide", slots=2),
                        run_all.Step(note("b"), "b")])
    # "b" would fit beside "a" but is listed after "wide", which waits for both slots
    assert log.read_text().split() == ["start-a", "end-a", "start-wide", "end-wide", "start-b", "end-b"]


def test_drive_sets_made_in_one_process_each_fail_alone(tmp_path, capsys):
    """learn.apps.generate_sets (make run's drive sets): a set whose config or plan is wrong gets its
    one-line error and the others are still made; the exit status says that one failed."""
    from learn.apps import generate_sets
    from learn.data import open_dataset

    small = ["fleet=passenger_205_55r16", "n_drives=4", "drive.duration_s=60", "drive.revolution_rate_Hz=0.5",
             "storage.n_angles=256", "storage.drives_per_shard=2", "progress=false", "workers=1",
             "mlflow.enabled=false"]
    jobs = [["generate_drives", [f"out_dir={tmp_path / 'a'}", *small]],
            ["generate_drives", [f"out_dir={tmp_path / 'bad_key'}", *small, "no_such_key=1"]],
            ["generate_drives", [f"out_dir={tmp_path / 'bad_value'}", *small, "n_drives=0"]],
            ["generate_drives", [f"out_dir={tmp_path / 'b'}", *small, "seed=7"]]]
    (tmp_path / "jobs.json").write_text(json.dumps(jobs))
    assert generate_sets.main([str(tmp_path / "jobs.json")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error: ")]
    assert len(err) == 2 and "no_such_key" in err[0] and "n_drives" in err[1], err
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    assert len(a.labels) > 0 and len(b.labels) > 0 and (a.strain[:10] != b.strain[:10]).any()  # two seeds
    assert not (tmp_path / "bad_value" / "manifest.json").exists()
    (tmp_path / "jobs.json").write_text('{"not": "a list"}')
    assert generate_sets.main([str(tmp_path / "jobs.json")]) == 2
    assert generate_sets.main([]) == 2
    assert capsys.readouterr().err.count("error: ") == 2  # one line each, before any work
