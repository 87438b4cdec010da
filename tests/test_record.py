# SPDX-License-Identifier: Apache-2.0
"""``python -m warpswarm.record``: a short rollout by a controller writes the top-down PNG; bad input stops with a
message and writes nothing."""

import pytest

from warpswarm.record import main


def test_a_controller_rollout_writes_the_png(tmp_path, capsys):
    png = tmp_path / "tracks.png"
    assert main(["--scene", "position_exchange", "--n", "4", "--seconds", "0.2", "--png", str(png),
                 "--controller", "geodesic_queue", "--device", "cpu"]) == 0
    assert png.stat().st_size > 10_000 and f"wrote {png}" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--controller", "nope"], "unknown controller 'nope'"),
    (["--controller", "queue", "--nav", "default"], "not allowed with argument"),
])
def test_bad_method_exits_before_building(tmp_path, capsys, args, message):
    png = tmp_path / "x.png"
    with pytest.raises(SystemExit) as err:
        main(["--scene", "position_exchange", "--n", "4", "--png", str(png), *args])
    assert err.value.code == 2 and message in capsys.readouterr().err and not png.exists()


def test_missing_checkpoint_exits_with_a_message(tmp_path, capsys):
    png = tmp_path / "x.png"
    assert main(["--scene", "position_exchange", "--n", "4", "--png", str(png), "--controller", "queue",
                 "--loco", str(tmp_path / "missing.pt"), "--device", "cpu"]) == 2
    assert "no checkpoint at" in capsys.readouterr().err and not png.exists()
