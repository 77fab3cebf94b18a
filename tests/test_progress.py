"""Progress bars: a live bar on a terminal, one summary line otherwise, counts across processes."""

import io
import sys

from drake_tactile import progress
from drake_tactile.progress import Progress, progress_bar


def test_not_a_terminal_prints_only_the_summary(capsys):
    bar = Progress(3, "collect ball", "trial")
    for _ in range(3):
        bar.update(1, "hand rmse 0.1 mm")
    assert capsys.readouterr().err == ""
    bar.close("collect ball: 3 trials")
    bar.close("again")  # at most one summary line
    assert capsys.readouterr().err == "collect ball: 3 trials\n"
    assert bar.n == 3


def test_progress_bar_iterates_and_summarises(capsys):
    assert list(progress_bar([1, 2, 3], "replays", "replay")) == [1, 2, 3]
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("replays: 3 replays in ")
    assert list(progress_bar(iter([1]), "x", enabled=False)) == [1]
    assert capsys.readouterr().err == ""


def test_terminal_draws_a_bar_then_the_summary(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    with Progress(4, "train torque_m0.005", "epoch") as bar:
        for _ in range(4):
            bar.update(1)
        bar.close("torque_m0.005: trained")
    out = stream.getvalue()
    assert "train torque_m0.005:   0%" in out and "0/4" in out  # drawn (tqdm redraws at most every 0.1 s)
    assert out.rstrip("\n").endswith("torque_m0.005: trained")


def test_lwpr_fit_reports_each_epoch_without_changing_the_fit():
    import numpy as np

    from drake_tactile.lwpr import LWPR

    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (400, 2))
    Y = np.sin(3 * X[:, :1]) + X[:, 1:] ** 2
    seen = []
    a = LWPR(n_epochs=3, random_state=1).fit(X, Y, on_epoch=seen.append)
    b = LWPR(n_epochs=3, random_state=1).fit(X, Y)
    assert seen == [1, 2, 3]
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
