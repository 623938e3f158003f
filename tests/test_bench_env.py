"""``pantogym bench --env``: env steps per second, the resets' cost and where the vector env's time goes."""

from __future__ import annotations

import json


def test_bench_env_accounts_for_the_resets_and_the_vector_envs_time(capsys):
    # a benchmark, not a timed test: it must run and account for its time consistently
    from pantogym.cli import main

    assert main(["bench", "--env", "--repeats", "1", "--num-envs", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for r in report["single"] + report["vector"]:
        rate, with_resets = r["steps_per_s"], r["steps_per_s_with_resets"]
        assert 0.0 < with_resets["median"] < rate["median"]  # a reset takes time
    (vector,) = report["vector"]
    assert (vector["num_envs"], vector["episodes"]) == (2, 1)
    share = vector["share_pct"]
    assert set(share) == {"control_step", "resets", "rest"}
    assert all(0.0 < value < 100.0 for value in share.values())  # each part took some of the wall time, none all of it
    assert abs(sum(share.values()) - 100.0) < 1e-9
    # the stepping takes most of it: 2 copies of 1 237 steps against their 2 line draws (about 10 ms each)
    assert share["control_step"] > share["resets"]


def test_bench_env_prints_the_vector_envs_shares(capsys):
    from pantogym.cli import main

    assert main(["bench", "--env", "--repeats", "1", "--num-envs", "1"]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("native vector env"))
    assert "with resets" in header and "% control step / resets / rest" in header
    row = next(line for line in out.splitlines() if line.startswith("pantogym/Pantograph-v1  1"))
    assert row.count(" / ") == 6  # min / median / max of the rate, the same with resets, the three shares
