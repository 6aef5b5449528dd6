"""The scaling benchmark's table: rates from wall times, medians over rounds."""

from nesy_maniskill.jobs.bench.scaling import SETTINGS, Measurement, table


def test_table_rates_and_medians():
    def m(label, wall, episode_s, par):
        return Measurement(label, 8, 0, wall, 1.0, 2.0, {}, par, episode_s)

    rows = [m("pool, 2 workers", 80.0, 4.0, 2), m("pool, 2 workers", 160.0, 2.0, 2), m("ray, 1 actor", 36.0, 3.6, 1)]
    assert rows[0].per_hour == 360.0 and rows[0].steady_per_hour == 1800.0
    lines = table(rows).splitlines()
    assert len(lines) == 4  # header, rule, one line per setting
    assert lines[2] == "| pool, 2 workers | 8 | 0 | 80, 160 | 270 | 3.0 | 2700 | 1.0-2.0 |"
    assert lines[3] == "| ray, 1 actor | 8 | 0 | 36 | 800 | 3.6 | 1000 | 1.0-2.0 |"
    assert set(SETTINGS) == {"pool, 2 workers", "ray, 1 actor", "ray, 2 actors"}


def test_json_holds_the_tables_figures():
    from nesy_maniskill.jobs.bench.scaling import as_json

    rows = [Measurement("pool, 2 workers", 8, 0, 80.0, 1.0, 2.0, {}, 2, 4.0),
            Measurement("pool, 2 workers", 8, 1, 160.0, 1.5, 3.0, {}, 2, 2.0)]
    pool = as_json(rows)["settings"]["pool, 2 workers"]
    assert pool["wall_s"] == [80.0, 160.0] and pool["crashed"] == 1
    assert pool["episodes_per_hour"] == 270.0 and pool["median_episode_s"] == 3.0
    assert pool["episodes_per_hour_once_started"] == 2700.0 and pool["load"] == [1.0, 3.0]
