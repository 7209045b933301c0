"""Tests for uotcs_core.control.fuzzy: agreement with scikit-fuzzy, symmetry, validation, rule text."""

import itertools

import numpy as np
import pytest

from _fuzzy_oracle import evaluate_reference

from uotcs_core.control.fuzzy import (
    ELEVATION_CENTERS,
    MACVICAR_WHELAN,
    PAPER_TABLE,
    PITCH_CENTERS,
    SET_NAMES,
    RuleBase,
    membership,
    output_membership,
    table_to_text,
)

fuzz = pytest.importorskip("skfuzzy")  # test-only dependency
from skfuzzy.defuzzify.exceptions import EmptyMembershipError  # noqa: E402

TABLES = {"paper": PAPER_TABLE, "mvw": MACVICAR_WHELAN}
LAYOUTS = {"elevation": ELEVATION_CENTERS, "pitch": PITCH_CENTERS}
COMBOS = list(itertools.product(TABLES, LAYOUTS))
# 0.0625 steps hit 0 and +-1 exactly; k/3 adds the kinks of the surface; +-1.25 tests clipping.
GRID = np.union1d(np.linspace(-1.25, 1.25, 41), np.arange(-3, 4) / 3)
UNIVERSE = np.linspace(-1.0, 1.0, 601)  # every input peak and every output centre is a node
TOL = 2e-3


def _trimfs(centers):
    """The seven sets as scikit-fuzzy triangles: feet at the neighbouring centres."""
    c = list(centers)
    return np.array([fuzz.trimf(UNIVERSE, [c[max(i - 1, 0)], c[i], c[min(i + 1, 6)]]) for i in range(7)])


def _skfuzzy_system(table, centers, e, de):
    """The same Mamdani system built from scikit-fuzzy's primitives (min/min/max/centroid).

    Returns the outputs and a mask of points where scikit-fuzzy could not defuzzify.
    """
    in_sets, out_sets = _trimfs(np.linspace(-1, 1, 7)), _trimfs(centers)
    # zero_outside_x=False holds the edge value beyond the universe, i.e. clips the input.
    mu_e = np.array([fuzz.interp_membership(UNIVERSE, m, e, zero_outside_x=False) for m in in_sets]).T
    mu_de = np.array([fuzz.interp_membership(UNIVERSE, m, de, zero_outside_x=False) for m in in_sets]).T
    aggregate = np.zeros((len(e), UNIVERSE.size))
    for (i, j), o in np.ndenumerate(table):
        if o >= 0:
            strength = np.fmin(mu_e[:, i], mu_de[:, j])
            aggregate = np.fmax(aggregate, np.fmin(strength[:, None], out_sets[o]))
    out, empty = np.zeros(len(e)), np.zeros(len(e), dtype=bool)
    for n in range(len(e)):
        try:
            out[n] = fuzz.defuzz(UNIVERSE, aggregate[n], "centroid")
        except EmptyMembershipError:
            empty[n] = True
    return out, empty


@pytest.mark.parametrize("table_name, layout", COMBOS)
def test_agrees_with_scikit_fuzzy_on_dense_grid(table_name, layout):
    rb = RuleBase(TABLES[table_name], LAYOUTS[layout])
    e, de = (a.ravel() for a in np.meshgrid(GRID, GRID, indexing="ij"))
    expected, empty = _skfuzzy_system(TABLES[table_name], LAYOUTS[layout], e, de)
    got = rb.evaluate(e, de)
    # The one point where no rule fires (PAPER_TABLE's "none" at e = de = 0): scikit-fuzzy
    # raises EmptyMembershipError, this module defines the output as 0.0.
    if table_name == "paper":
        assert np.flatnonzero(empty).tolist() == np.flatnonzero((e == 0) & (de == 0)).tolist()
    else:
        assert not empty.any()
    assert np.all(got[empty] == 0.0)
    deviation = np.abs(got[~empty] - expected[~empty]).max()
    print(f"{table_name}/{layout}: max |fuzzy - skfuzzy| = {deviation:.2e}")
    assert deviation < TOL


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # inside skfuzzy.control, numpy 2
@pytest.mark.parametrize("table_name, layout", COMBOS)
def test_agrees_with_skfuzzy_control_engine(table_name, layout):
    ctrl = pytest.importorskip("skfuzzy.control")
    table, centers = TABLES[table_name], LAYOUTS[layout]
    e_var, de_var = ctrl.Antecedent(UNIVERSE, "e"), ctrl.Antecedent(UNIVERSE, "de")
    u_var = ctrl.Consequent(UNIVERSE, "u")  # default: centroid, min/max
    for name, mi, mo in zip(SET_NAMES, _trimfs(np.linspace(-1, 1, 7)), _trimfs(centers)):
        e_var[name], de_var[name], u_var[name] = mi, mi, mo
    rules = [
        ctrl.Rule(e_var[SET_NAMES[i]] & de_var[SET_NAMES[j]], u_var[SET_NAMES[o]])
        for (i, j), o in np.ndenumerate(table)
        if o >= 0
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    rb = RuleBase(table, centers)
    for e, de in [(0.21, -0.47), (-0.8, 0.05), (1.3, 0.4), (0.5, -1.6), (-0.02, 0.01)]:
        sim.input["e"], sim.input["de"] = e, de
        sim.compute()
        assert abs(rb.evaluate(e, de) - sim.output["u"]) < TOL


@pytest.mark.parametrize("table_name, layout", COMBOS)
def test_exact_matches_sampled_reference(table_name, layout):
    rb = RuleBase(TABLES[table_name], LAYOUTS[layout])
    rng = np.random.default_rng(1)
    e, de = rng.uniform(-1.1, 1.1, (2, 300))
    np.testing.assert_allclose(rb.evaluate(e, de), evaluate_reference(rb, e, de), atol=2e-5)
    assert evaluate_reference(rb, 0.0, 0.0) == pytest.approx(rb.evaluate(0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("layout, dip", [("elevation", 0.035), ("pitch", 0.045)])
def test_macvicar_whelan_is_odd_and_nearly_monotonic(layout, dip):
    rb = RuleBase(MACVICAR_WHELAN, LAYOUTS[layout])
    g = np.linspace(-1.2, 1.2, 241)
    u = rb.evaluate(g[:, None], g[None, :])
    np.testing.assert_allclose(u[::-1, ::-1], -u, atol=1e-12)  # u(-e, -de) = -u(e, de)
    assert u[120, 120] == 0.0
    # Along the axes the surface is monotonic in e (and in de) ...
    assert np.all(np.diff(u[:, 120]) >= -1e-12) and np.all(np.diff(u[120, :]) >= -1e-12)
    assert np.all(np.diff(rb.evaluate(g, 0.5)) >= -1e-12)
    # ... but min-implication + centroid is not monotonic everywhere: where an end set is
    # clipped lower, its centroid moves inward. The dip is bounded (measured 0.030 / 0.042).
    deficit = np.maximum.accumulate(u, axis=0) - u
    assert 0.0 < deficit.max() < dip
    # It is the method, not the compiled kernel: the sampled reference shows the same dip.
    e = np.array([-0.7617, -0.7117])
    ref = evaluate_reference(rb, e, -0.2883)
    assert ref[1] < ref[0]
    np.testing.assert_allclose(rb.evaluate(e, -0.2883), ref, atol=2e-5)


def test_tables_as_specified():
    i, j = np.indices((7, 7))
    assert np.array_equal(MACVICAR_WHELAN, np.clip(i + j - 3, 0, 6))
    assert PAPER_TABLE.dtype.kind == "i" and PAPER_TABLE.shape == (7, 7)
    assert PAPER_TABLE[3, 3] == -1 and (PAPER_TABLE >= 0).sum() == 48
    # the paper's worked example: IF e is ZR and de is PS THEN u is PS
    assert PAPER_TABLE[3, 4] == SET_NAMES.index("PS")
    # as printed, Table 3 is not antisymmetric (SPEC section 4)
    assert not np.array_equal(6 - PAPER_TABLE[::-1, ::-1], PAPER_TABLE)
    with pytest.raises(ValueError):
        PAPER_TABLE[0, 0] = 3  # shared constants are read-only


def test_no_rule_cell_returns_zero_and_neighbours_fire():
    rb = RuleBase(PAPER_TABLE, ELEVATION_CENTERS)
    assert rb.evaluate(0.0, 0.0) == 0.0
    assert isinstance(rb.evaluate(0.0, 0.0), float)
    # just off the origin the lone PS / NS rule decides: a jump to about +-1/3
    assert rb.evaluate(1e-6, 0.0) == pytest.approx(1 / 3, abs=1e-5)
    assert rb.evaluate(0.0, -1e-6) == pytest.approx(-1 / 3, abs=1e-5)


def test_facts_the_controller_designer_relies_on():
    elevation = RuleBase(MACVICAR_WHELAN, ELEVATION_CENTERS)
    pitch = RuleBase(MACVICAR_WHELAN, PITCH_CENTERS)
    # largest output: NB/PB alone, the centroid of a half triangle
    assert elevation.evaluate(1.0, 1.0) == pytest.approx(8 / 9)
    assert pitch.evaluate(-1.0, -1.0) == pytest.approx(-0.8)
    # slope at the origin 3 (c_PM^2 - c_PS^2) / (2 c_PS): 1.5 and 2.25
    assert elevation.evaluate(1e-7, 0.0) / 1e-7 == pytest.approx(1.5, rel=1e-5)
    assert pitch.evaluate(0.0, 1e-7) / 1e-7 == pytest.approx(2.25, rel=1e-5)
    # narrower pitch sets halve the output for moderate errors
    assert pitch.evaluate(1 / 3, 0.0) == pytest.approx(elevation.evaluate(1 / 3, 0.0) / 2)
    # PAPER_TABLE: no action for a large error at rest, a relay in de at zero error
    paper = RuleBase(PAPER_TABLE, ELEVATION_CENTERS)
    np.testing.assert_allclose(paper.evaluate(np.array([2 / 3, 1.0, -1.0]), 0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(paper.evaluate(0.0, np.array([-0.9, -0.2, 0.2, 0.9])), [-1 / 3, -1 / 3, 1 / 3, 1 / 3])


def test_rule_base_copies_its_inputs():
    table, centers = np.array(MACVICAR_WHELAN), np.array(PITCH_CENTERS)
    rb = RuleBase(table, centers)
    table[0, 0], centers[1] = 6, -0.5  # the caller's arrays stay writeable ...
    assert rb.table[0, 0] == 0 and rb.output_centers[1] == -0.4  # ... and changes don't leak


def test_scalar_array_and_broadcast():
    rb = RuleBase(MACVICAR_WHELAN, PITCH_CENTERS)
    assert isinstance(rb.evaluate(0.3, -0.1), float)
    assert isinstance(rb.evaluate(np.float32(0.3), np.array(-0.1)), float)
    grid = rb.evaluate(np.linspace(-1, 1, 5)[:, None], np.linspace(-1, 1, 3))
    assert grid.shape == (5, 3)
    assert grid[4, 1] == pytest.approx(rb.evaluate(1.0, 0.0))
    assert rb.evaluate(5.0, -np.inf) == rb.evaluate(1.0, -1.0)  # inputs are clipped
    for bad in [(np.nan, 0.0), (0.0, float("nan")), ([0.1, np.nan], 0.0)]:
        with pytest.raises(ValueError, match="NaN"):
            rb.evaluate(*bad)
    with pytest.raises(ValueError):
        rb.evaluate(np.zeros(3), np.zeros(4))


def test_membership_functions():
    mu = membership(np.array([-2.0, -1.0, 0.0, 0.5, 1 / 3]))
    assert mu.shape == (5, 7)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0)  # uniform sets form a partition
    assert mu[0, 0] == 1.0 and mu[2, 3] == 1.0 and mu[2, 2] == 0.0 and mu[2, 4] == 0.0
    np.testing.assert_allclose(mu[3, 4:6], [0.5, 0.5])
    out = output_membership(np.array([-1.5, 0.05, 0.1, 0.25, 1.0]), PITCH_CENTERS)
    np.testing.assert_allclose(out[0], 0.0)  # outside the output universe
    np.testing.assert_allclose(out[1, 3:5], [0.5, 0.5])
    np.testing.assert_allclose(out[2, 4], 1.0)
    np.testing.assert_allclose(out[3, 4:6], [0.5, 0.5])
    assert out[4, 6] == 1.0


@pytest.mark.parametrize(
    "table, match",
    [
        (np.zeros((7, 6), int), r"shape \(7, 7\).*\(7, 6\)"),
        (np.full((7, 7), 7), r"= 7 is not allowed.*0\.\.6"),
        (np.full((7, 7), -2), r"-2 is not allowed"),
        (np.full((7, 7), 2.5), r"2\.5 is not allowed"),
        (np.full((7, 7), "PS"), r"integers"),
    ],
)
def test_table_validation(table, match):
    with pytest.raises(ValueError, match=match):
        RuleBase(table, ELEVATION_CENTERS)


def test_table_validation_names_the_cell():
    bad = np.array(MACVICAR_WHELAN)
    bad[2, 5] = 9
    with pytest.raises(ValueError, match=r"e=NS, de=PM\] = 9"):
        RuleBase(bad, ELEVATION_CENTERS)
    assert RuleBase(np.array(MACVICAR_WHELAN, dtype=float), ELEVATION_CENTERS).table.dtype == np.int64


@pytest.mark.parametrize(
    "centers, match",
    [
        ((-1, 0, 1), "7 values"),
        ((-1, -0.4, -0.1, 0, 0.1, 0.4, 0.9), "end at 1"),
        ((-0.9, -0.4, -0.1, 0, 0.1, 0.4, 1), "start at -1"),
        ((-1, -0.4, -0.1, 0, 0.1, 0.1, 1), "strictly increasing.*PS = 0.1 >= PM = 0.1"),
        ((-1, -0.4, np.nan, 0, 0.1, 0.4, 1), "finite"),
        (("a",) * 7, "7 numbers"),
    ],
)
def test_centre_validation(centers, match):
    with pytest.raises(ValueError, match=match):
        RuleBase(MACVICAR_WHELAN, centers)


@pytest.mark.parametrize("table", [PAPER_TABLE, MACVICAR_WHELAN])
def test_text_round_trip(table):
    text = table_to_text(table)
    assert "IF e IS ZR AND de IS PS THEN u IS" in text
    rb = RuleBase.from_text(text, PITCH_CENTERS)
    assert np.array_equal(rb.table, table)
    assert rb.to_text() == text


def test_text_syntax_is_forgiving():
    text = """
    # elevation rules for a lesson
    if E is ns and DE is zr then U is NS     # lower case works
    IF (e IS PS) AND (de IS ZR) THEN (u IS PS)
    IF de IS ZR AND e IS ZR THEN u IS none
    IF e IS PS AND de IS ZR THEN u IS PS
    """
    rb = RuleBase.from_text(text, ELEVATION_CENTERS)
    assert rb.table[2, 3] == 2 and rb.table[4, 3] == 4
    assert (rb.table >= 0).sum() == 2  # missing pairs have no rule
    assert rb.evaluate(0.0, 0.0) == 0.0
    assert rb.evaluate(1 / 3, 0.0) == pytest.approx(1 / 3)


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "IF e IS PS AND de IS ZR THEN u IS PS\nIF e IS PS de IS ZR THEN u IS PS",
            r"line 2: expected 'IF e IS <set> AND de IS <set> THEN u IS <set>'",
        ),
        ("\n# c\nIF e IS PX AND de IS ZR THEN u IS PS", r"line 3: unknown set 'PX' for e; expected one of NB, NM"),
        ("IF e IS PS AND de IS ZR THEN u IS big", r"line 1: unknown set 'big' for u.*or none"),
        ("IF e IS PS AND x IS ZR THEN u IS PS", r"line 1: premises must be about e and de"),
        ("IF e IS PS AND de IS ZR THEN y IS PS", r"line 1: the consequent must be about u"),
        (
            "IF e IS PS AND de IS ZR THEN u IS PS\n\nIF e IS PS AND de IS ZR THEN u IS PM",
            r"line 3: e IS PS AND de IS ZR already has output PS \(line 1\)",
        ),
        ("# nothing here\n", r"no rule"),
    ],
)
def test_text_errors_name_the_line(text, match):
    with pytest.raises(ValueError, match=match):
        RuleBase.from_text(text, ELEVATION_CENTERS)


def test_deterministic_and_read_only():
    rb = RuleBase(PAPER_TABLE, PITCH_CENTERS)
    e = np.linspace(-1, 1, 101)
    assert np.array_equal(rb.evaluate(e, e[::-1]), rb.evaluate(e, e[::-1]))
    with pytest.raises(ValueError):
        rb.output_centers[1] = 0.0
    assert "48 rules" in repr(rb)
