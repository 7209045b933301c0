"""The generated dynamics are what the derivation produces from the DH table today."""

import pytest

from uotcs_core.model import derivation


@pytest.mark.slow  # sympy: 3.3 s at load 5 (41 s with trigsimp)
def test_regenerating_gives_the_checked_in_code():
    pytest.importorskip("sympy")
    fresh = derivation.generate_source()
    checked_in = derivation.GENERATED_PATH.read_text(encoding="utf-8")
    assert fresh == checked_in, "run `python -m uotcs_core.model.derivation` and commit the result"


def test_generated_file_is_marked_and_uses_param_order():
    from uotcs_core import PARAM_NAMES
    from uotcs_core.model import _generated_dynamics

    assert "GENERATED" in derivation.GENERATED_PATH.read_text(encoding="utf-8").splitlines()[0]
    assert _generated_dynamics.PARAM_ORDER == PARAM_NAMES
