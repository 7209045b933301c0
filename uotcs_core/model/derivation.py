"""Offline symbolic derivation of the equations of motion (Euler-Lagrange, paper eqs. 2-7).

Run ``python -m uotcs_core.model.derivation`` (needs the ``derive`` extra: sympy) to regenerate
``uotcs_core/model/_generated_dynamics.py``. Nothing here runs at import time of the package;
the simulator only uses the generated, checked-in code. ``tests/test_derivation.py``
regenerates the text and compares it with the checked-in file.

The derivation is driven by the same data as the numeric kinematics: ``DH_TABLE`` gives
the homogeneous transforms T_i, ``BODIES`` the mass, centre-of-mass frame and diagonal
inertia of each body, ``THRUSTS`` the frames the two rotor forces act in.

* inertia matrix      D(q)  = Σ_b m_b Jv_bᵀ Jv_b + Jω_bᵀ R_b I_b R_bᵀ Jω_b        (eq. 4)
  (Jv = ∂p/∂q of the body's DH position; Jω from the joint axes z along its DH chain)
* Coriolis/centripetal C(q, q̇) q̇ from the Christoffel symbols of D               (eq. 3)
* gravity             g(q)  = ∂V/∂q with V = Σ_b m_b g z_b
* thrust              τ     = Σ_k Jv_kᵀ R_k [0, 0, F_k]ᵀ = B(q) u                (eqs. 5-7)
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from types import SimpleNamespace

from .kinematics import BODIES, DH_TABLE, JOINT_NAMES, THRUSTS, dh_transform
from .params import PARAM_NAMES

GENERATED_PATH = Path(__file__).with_name("_generated_dynamics.py")
RATE_NAMES = tuple(f"{n}_rate" for n in JOINT_NAMES)


def _sympy():
    try:
        import sympy
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the derivation needs sympy: pip install -e '.[derive]'") from exc
    return sympy


def _trig_reduce(sp, expr, angles):
    """``expr`` (a polynomial in sin and cos of ``angles``) in its canonical form: every
    sin(x)**n as sin(x)**(n % 2) * (1 - cos(x)**2)**(n // 2), expanded, common factors
    pulled out (``gcd_terms``). Exact (only sin² + cos² = 1) and a unique form per
    polynomial. For this model's terms it is exactly what ``sympy.trigsimp`` returned (the
    checked-in code, which tests/test_derivation.py compares, was made with it), and the
    whole ``generate_source`` takes 1.8 s in a fresh process instead of 25 s with trigsimp
    (sympy 1.14, load average 0.7)."""
    expr = sp.expand(expr)
    for x in angles:
        s, c = sp.sin(x), sp.cos(x)
        expr = sp.expand(
            expr.replace(
                lambda a, s=s: a.is_Pow and a.base == s and a.exp.is_Integer and a.exp >= 2,
                lambda a, s=s, c=c: s ** (a.exp % 2) * (1 - c**2) ** (a.exp // 2),
            )
        )
    return sp.gcd_terms(expr)


def derive_model():
    """Symbolic D(q), C(q, q̇)q̇, g(q), B(q) and V(q) from the DH table and body list.

    Returns a dict of sympy expressions plus the symbols used.
    """
    sp = _sympy()
    q = sp.symbols(JOINT_NAMES, real=True)
    qd = sp.symbols(RATE_NAMES, real=True)
    par = {name: sp.Symbol(name, real=True) for name in PARAM_NAMES}
    s = SimpleNamespace(pi=sp.pi, **par, **dict(zip(JOINT_NAMES, q)))

    poses = {"O0": sp.eye(4)}
    # Each frame's angular-velocity Jacobian, accumulated along its chain: in DH, joint
    # angle theta_i turns frame i about z of its parent, so row i adds z_parent ∂theta_i/∂q.
    jw = {"O0": sp.zeros(3, 3)}
    for row in DH_TABLE:
        link = dh_transform(row.a(s), row.alpha(s), row.d(s), row.theta(s), lib=sp)
        poses[row.name] = poses[row.parent] * link
        axis = poses[row.parent][:3, 2]
        rates = sp.Matrix([[sp.diff(row.theta(s), qi) for qi in q]])
        jw[row.name] = jw[row.parent] + axis * rates

    qvec = sp.Matrix(q)
    D = sp.zeros(3, 3)
    V = sp.Integer(0)
    for body in BODIES:
        pose = poses[body.frame]
        R, p = pose[:3, :3], pose[:3, 3]
        Jv = p.jacobian(qvec)
        Jw = jw[body.frame]
        m = par[body.mass]
        inertia = sp.diag(*(par[n] for n in body.inertia))
        D += m * Jv.T * Jv + Jw.T * R * inertia * R.T * Jw
        V += m * par["g"] * p[2]
    # D is symmetric term by term (a sum of J^T M J), so its expanded entries D_ij and D_ji
    # are the same expression: simplify the six of the upper triangle and mirror them.
    expanded = D.applyfunc(sp.expand)
    for i in range(3):
        for j in range(i + 1, 3):
            if expanded[i, j] != expanded[j, i]:
                raise ValueError(f"D(q) is not symmetric in its expanded entries ({i}, {j})")
    upper = {(i, j): _trig_reduce(sp, expanded[i, j], q) for i in range(3) for j in range(i, 3)}
    D = sp.Matrix(3, 3, lambda i, j: upper[min(i, j), max(i, j)])

    # C(q, q̇) q̇ with c_ijk = ½ (∂D_kj/∂q_i + ∂D_ki/∂q_j − ∂D_ij/∂q_k)
    coriolis = []
    for k in range(3):
        ck = sp.Integer(0)
        for i in range(3):
            for j in range(3):
                cijk = sp.Rational(1, 2) * (D[k, j].diff(q[i]) + D[k, i].diff(q[j]) - D[i, j].diff(q[k]))
                ck += cijk * qd[i] * qd[j]
        coriolis.append(sp.expand(ck))

    gravity = [_trig_reduce(sp, V.diff(qi), q) for qi in q]

    B = sp.zeros(3, len(THRUSTS))
    for col, (_, frame) in enumerate(THRUSTS):
        pose = poses[frame]
        force = pose[:3, 2]  # unit thrust along the motor's z axis, in world coordinates
        Jv = pose[:3, 3].jacobian(qvec)
        B[:, col] = (Jv.T * force).applyfunc(lambda e: _trig_reduce(sp, e, q))

    return {
        "q": q,
        "qd": qd,
        "params": par,
        "D": D,
        "coriolis": coriolis,
        "gravity": gravity,
        "B": B,
        "V": _trig_reduce(sp, V, q),
    }


_HEADER = '''"""GENERATED by ``python -m uotcs_core.model.derivation`` — do not edit by hand.

Euler-Lagrange terms of the UOTCS helicopter derived symbolically from
``uotcs_core.kinematics.DH_TABLE`` and ``BODIES`` (sympy {version}).

Every function takes ``p`` indexable by parameter position (``PARAM_NAMES`` order:
a 1-D array for one helicopter, or shape (n_params, ...) for a batch) and the joint
angles/rates as scalars or broadcastable arrays. The functions are plain numpy code so
that numba can compile them unchanged.
"""

from numpy import cos, sin

PARAM_ORDER = {param_order!r}
LANES = {lanes}  # helicopters per block of the lane kernel (all_terms_lane)
TRIG_ROW = {trig_row}  # the block's row of sin(elevation); cos(elevation), sin(pitch), cos(pitch) follow
'''


def _function(sp, name, doc, args, outputs, par):
    """Python source of one function computing ``outputs`` with shared sub-expressions."""
    replacements, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = set().union(*(e.free_symbols for e in reduced), *(e.free_symbols for _, e in replacements))
    lines = [f"def {name}(p, {', '.join(args)}):", f'    """{doc}"""']
    for index, pname in enumerate(PARAM_NAMES):
        if par[pname] in used:
            lines.append(f"    {pname} = p[{index}]")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {sp.pycode(expr, fully_qualified_modules=False)}")
    body = ", ".join(sp.pycode(e, fully_qualified_modules=False) for e in reduced)
    lines.append(f"    return ({body},)" if len(reduced) == 1 else f"    return ({body})")
    return "\n".join(lines)


# The lane kernel's layout (``_kernels.rk4_batch``): a block of LANES helicopters side by
# side, one row of LANES floats per quantity, so that the compiler computes LANES of them
# with vector instructions (the scalar kernel cannot: every helicopter is one long chain).
LANES = 64
_TRIG = (("sin(elevation)", 0), ("cos(elevation)", 1), ("sin(pitch)", 2), ("cos(pitch)", 3))


def _lane_function(scalar_source: str) -> str:
    """``all_terms`` rewritten for one lane ``j`` of a block ``a`` (rows of LANES floats):
    the parameters in rows 0.., sin/cos of elevation and pitch in the rows after them
    (computed once per stage by the kernel: a call to sin or cos stops vectorisation).
    A textual rewrite of the printed function, so the arithmetic stays the same operation
    for operation (``x**2`` is the product numba computes for it anyway)."""
    head = "def all_terms(p, travel, elevation, pitch, travel_rate, elevation_rate, pitch_rate):"
    if not scalar_source.startswith(head):
        raise ValueError("all_terms' signature changed: update derivation._lane_function")
    body = scalar_source[len(head) :]
    body = re.sub(r"\bp\[(\d+)\]", r"a[\1 * LANES + j]", body)
    for call, k in _TRIG:
        body = body.replace(call, f"a[{len(PARAM_NAMES) + k} * LANES + j]")
    body = re.sub(r"\b([A-Za-z_]\w*)\*\*2\b", r"(\1*\1)", body)
    left = re.search(r"\b(sin|cos)\(|\*\*|\btravel\b|\belevation\b|\bpitch\b", body)
    if left:
        raise ValueError(f"all_terms uses {left.group(0)!r}, which the lane rewrite does not handle")
    body = body.replace(
        '"""D upper (6), C q̇ (3), g (3), B (6) in one pass, for the kernels."""',
        '"""``all_terms`` for lane j of a block (rows of LANES floats: the '
        'parameters, then sin/cos of elevation and pitch)."""',
        1,
    )
    return "def all_terms_lane(a, j, travel_rate, elevation_rate, pitch_rate):" + body


def generate_source() -> str:
    """The full text of ``_generated_dynamics.py``."""
    sp = _sympy()
    model = derive_model()
    q = [str(s) for s in model["q"]]
    qd = [str(s) for s in model["qd"]]
    D, B = model["D"], model["B"]
    d_upper = [D[0, 0], D[0, 1], D[0, 2], D[1, 1], D[1, 2], D[2, 2]]
    b_flat = [B[r, c] for r in range(3) for c in range(B.shape[1])]
    par = model["params"]
    parts = [
        _HEADER.format(version=sp.__version__, param_order=PARAM_NAMES, lanes=LANES, trig_row=len(PARAM_NAMES)),
        _function(
            sp, "mass_matrix_upper", "Upper triangle of D(q): D00, D01, D02, D11, D12, D22 [kg m^2].", q, d_upper, par
        ),
        _function(
            sp, "coriolis_vector", "C(q, q̇) q̇ [N m], from the Christoffel symbols of D.", q + qd, model["coriolis"], par
        ),
        _function(sp, "gravity_vector", "g(q) = ∂V/∂q [N m].", q, model["gravity"], par),
        _function(
            sp,
            "thrust_matrix",
            "B(q) with τ = B(q) (Ff, Fb), row-major: B00, B01, B10, B11, B20, B21 [m].",
            q,
            b_flat,
            par,
        ),
        _function(
            sp, "potential_energy", "V(q) = Σ m g z [J] (zero at the elevation pivot height).", q, [model["V"]], par
        ),
    ]
    terms = _function(
        sp,
        "all_terms",
        "D upper (6), C q̇ (3), g (3), B (6) in one pass, for the kernels.",
        q + qd,
        d_upper + list(model["coriolis"]) + list(model["gravity"]) + b_flat,
        par,
    )
    parts += [terms, _lane_function(terms)]
    return "\n\n\n".join(parts) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with the checked-in file")
    parser.add_argument("--out", type=Path, default=GENERATED_PATH)
    args = parser.parse_args(argv)
    source = generate_source()
    if args.check:
        same = args.out.exists() and args.out.read_text(encoding="utf-8") == source
        print(f"{args.out}: {'up to date' if same else 'OUT OF DATE — run python -m uotcs_core.model.derivation'}")
        return 0 if same else 1
    args.out.write_text(source, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
