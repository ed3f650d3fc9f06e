"""Training from Python has `meshformer train`'s semantics: the run's files, refusals by name,
and a run resumed in pieces equal to the run done in one go."""

from pathlib import Path

import pytest

from meshformer import model

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "mnist"
TINY = dict(preset="tiny", batch=4, train_n=64, eval_every=2, eval_n=8, checkpoint_every=2,
            data=DATA)


def test_train_resume_and_refusals(tmp_path):
    piece = tmp_path / "piece"
    r = model.train(piece, steps=4, stop_after=2, **TINY)
    assert r["end"] == "stopped" and r["step"] == 2
    assert (piece / "checkpoint.safetensors").exists() and (piece / "metrics.jsonl").exists()
    with pytest.raises(ValueError, match="holds a run"):
        model.train(piece, steps=4, **TINY)
    with pytest.raises(ValueError, match="--lr 0.5"):
        model.train(piece, steps=4, resume=True, **{**TINY, "lr": 0.5})
    assert model.train(piece, steps=4, resume=True, **TINY) == {
        "end": "finished", "step": 4, "checkpoint": str(piece / "checkpoint.safetensors")}
    whole = tmp_path / "whole"
    model.train(whole, steps=4, **TINY)
    # The same parameters: the same meshes, bit for bit.
    import numpy as np

    img = np.zeros((1, 28, 28))
    img[0, 6:22, 10:18] = 1.0
    pa = model.predict(img, model=piece / "checkpoint.safetensors")[0]["vertices"]
    pb = model.predict(img, model=whole / "checkpoint.safetensors")[0]["vertices"]
    assert np.array_equal(pa, pb)
    with pytest.raises(ValueError, match="resume and force"):
        model.train(piece, resume=True, force=True)


def test_the_loss_settings_are_the_runs(tmp_path):
    run = tmp_path / "run"
    r = model.train(run, steps=2, warmup=1, quality=0.02, sigma=5e-3, target="pixels",
                    hole_weight=2.0, centre_weight=0.5, **TINY)
    assert r["end"] == "finished"
    with pytest.raises(ValueError, match="--centre-weight 0"):
        model.train(run, steps=4, resume=True, centre_weight=0.0, **TINY)
    with pytest.raises(ValueError, match="centre_weight is -1"):
        model.train(tmp_path / "negative", steps=2, centre_weight=-1.0, **TINY)
    with pytest.raises(ValueError, match="--hole-weight 0"):
        model.train(run, steps=4, resume=True, hole_weight=0.0, **TINY)
    with pytest.raises(ValueError, match="hole_weight is -1"):
        model.train(tmp_path / "negative", steps=2, hole_weight=-1.0, **TINY)
    with pytest.raises(ValueError, match="--target grey"):
        model.train(run, steps=4, resume=True, target="grey", **TINY)
    with pytest.raises(ValueError, match="--sigma 0.01"):
        model.train(run, steps=4, resume=True, sigma=0.01, **TINY)
    # Not named, the run's own settings carry on.
    assert model.train(run, steps=4, resume=True, **TINY)["end"] == "finished"
    with pytest.raises(ValueError, match="loss target.*blue"):
        model.train(tmp_path / "other", steps=2, target="blue", **TINY)


def test_the_render_size_is_the_runs(tmp_path):
    run = tmp_path / "run"
    assert model.train(run, steps=2, target="centred", render=112, **TINY)["end"] == "finished"
    with pytest.raises(ValueError, match=r"--render 56 \(the run has 112\)"):
        model.train(run, steps=4, resume=True, render=56, **TINY)
    assert model.train(run, steps=4, resume=True, **TINY)["end"] == "finished"
