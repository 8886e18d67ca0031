"""Training progress where stderr is a log file: plain lines with the step, the time left and the loss."""

from __future__ import annotations


def test_training_progress_in_a_log_file_is_plain_lines_with_the_loss(monkeypatch, capsys):
    """A background training (stderr a file) cannot draw a bar: it writes a line now and then,
    with the step, the time left and the latest loss, and a last one when it ends."""
    from anchordream_cosmos.training.loss_log import LossProgress

    monkeypatch.delenv("ANCHORDREAM_PROGRESS", raising=False)   # CI runs with it 0
    monkeypatch.setenv("ANCHORDREAM_PROGRESS_EVERY", "0")
    with LossProgress(total=4, done=1) as progress:      # resumed at step 1
        for loss in (0.5, 0.25, 0.125):
            progress.advance(loss)
    err = capsys.readouterr().err.splitlines()
    assert [line.split(",")[0] for line in err] == ["training: 2/4 (50%)", "training: 3/4 (75%)",
                                                    "training: 4/4 (100%)", "training: 4/4 in 0 s"]
    assert err[0].endswith("loss 0.5000") and err[-1].endswith("last loss 0.1250")
    monkeypatch.setenv("ANCHORDREAM_PROGRESS", "0")
    with LossProgress(total=2, done=0) as progress:
        progress.advance(1.0)
    assert capsys.readouterr().err == ""
