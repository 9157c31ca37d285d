"""``python -m qdsega_torch.selfcheck``: what must hold on every CPU holds here, and the learner's
and the quasi-static model's digests are the reference machine's (each is one function of its
inputs on every CPU, so CI on another CPU checks that claim)."""

import json

import pytest

from qdsega_torch import selfcheck
from qdsega_torch.learning.qlearning import fast_backend_available


def test_selfcheck_passes_and_the_learner_is_the_reference_machines(tmp_path, capsys):
    out = tmp_path / "selfcheck.json"
    assert selfcheck.main(["--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["must_hold"] and all(report["must_hold"].values()), report["must_hold"]
    assert report["digests"]["learn"] == selfcheck.REFERENCE["learn"]
    assert report["digests"]["quasi_static_table"] == selfcheck.REFERENCE["quasi_static_table"]
    assert set(report["platform_functions_differ_from_libm"]) == {"exp", "cos", "sin", "sqrt", "atan2"}
    printed = capsys.readouterr().out
    assert "[ok] backends agree" in printed and "learn: same" in printed


@pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")
def test_a_broken_kernel_copy_is_reported_and_fails(monkeypatch):
    """The check can fail: with fpmath's exp off by one ulp the kernel no longer agrees."""
    import torch

    real = selfcheck.fpmath.exp
    monkeypatch.setattr(selfcheck.fpmath, "exp", lambda x: torch.nextafter(real(x), torch.zeros_like(x)))
    assert selfcheck.fpmath_checks(1000)["kernel_exp_is_fpmath"] is False
