"""``eis calibrate`` end to end (quick grid) and its bad-argument handling."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.calibrate import main
from services.perception.core.appearance import AppearanceModel


def test_bad_arguments_return_an_error_code(tmp_path):
    assert main(["--scenario", "no_such_scenario", "--out", str(tmp_path / "m.json")]) == 2
    assert main(["--from-data", str(tmp_path / "missing.npz"),
                 "--out", str(tmp_path / "m.json")]) == 2
    assert not (tmp_path / "m.json").exists()


@pytest.mark.slow
def test_quick_calibration_writes_a_loadable_model(tmp_path):
    out = tmp_path / "m.json"
    assert main(["--quick", "--out", str(out), "--data", str(tmp_path / "d.npz")]) == 0
    m = AppearanceModel.load(out)
    assert set(m.classes) == {"A", "B", "C"} and m.threshold == 12
    assert out.stat().st_size < 300_000
    # near face-on views succeed, far ones do not
    d = np.array([[1.5] * 6, [9.0] * 6])
    a = np.zeros((2, 6))
    p = m.p_at_least(12, "A", d, a)[:, 0]
    assert p[0] > 0.9 and p[1] < 0.3
