"""The C/Python boundary, declared once: the run structure and the constants both sides share.

``tm_run`` has four parts: ``par`` (set once from a config), ``inp`` (the current window's
inputs), ``st`` (loop state) and ``res`` (results). Its fields are declared below, in this
file only: :data:`Run` is the ctypes side, and :func:`header` writes ``run.h``, the C side,
with the divergence codes, MuJoCo's warning table, the follower laws' codes and the trace's
column groups, each taken from its one home in the Python package. The build writes ``run.h``
beside the compiler's output (``python -m twoarm_mj.loop.native.layout`` prints it to read),
and the library reports every field's offset, size and C type (``tm_field``), which the
loader compares with the ctypes side field by field before it runs anything.
"""

from __future__ import annotations

import ctypes
import itertools

from twoarm_mj.laws.direct_force import FEEDFORWARDS
from twoarm_mj.loop.divergence import BAD_WARNINGS, Code
from twoarm_mj.loop.trace import COLUMNS, col

__all__ = ["PARTS", "KINDS", "Run", "fields", "header"]

# (name, C type, count): count > 1 is an array; types are those of KINDS
PARTS = {
    "tm_params": ("par", [
        ("qb", "int", 1), ("qa", "int", 1), ("vb", "int", 1), ("va", "int", 1),  # SceneIndex
        ("ctrl_b", "int", 3), ("ctrl_a", "int", 3), ("site_a", "int", 1), ("site_g", "int", 1),
        ("site_o", "int", 1), ("body_a", "int", 1), ("body_g", "int", 1), ("ten_phi", "int", 1),
        ("steps", "int", 1), ("nsub", "int", 1), ("follower_law", "int", 1), ("trace_every", "int", 1),
        ("kpp", "double", 3), ("rest_phi", "double", 1), ("yaw_b", "double", 1),  # the plant's K_pp, rest angle
        ("controller_kpp", "double", 3), ("controller_rest_phi", "double", 1),  # the controller model's
        ("kpb", "double", 3), ("kdb", "double", 3), ("kpf", "double", 3), ("kdf", "double", 3),
        ("q_start", "double", 3), ("q_init_a", "double", 3),  # the initial state (batched runs)
        ("bias", "double", 3), ("alpha", "double", 1),  # sensor; alpha < 0: no filter
        ("limit_b", "double", 3), ("limit_a", "double", 3),  # torque limits (inf: none)
        ("det_scale", "double", 1), ("vmax", "double", 1), ("fmax", "double", 1), ("det_tol", "double", 1),
        ("lengths", "double", 3), ("origin_b", "double", 2), ("half_object", "double", 1),  # desired pose
        ("force_band", "double", 1), ("position_band", "double", 1),  # metrics of batched runs
        ("level_on", "int", 1), ("tail_start", "int", 1),  # quadratic forms of z = [E; F; E'; F'] streamed:
        ("level_form", "double", 144), ("tail_form", "double", 144),  # max over the run, max from tail_start
        ("controller_model", "const mjModel*", 1), ("controller_data", "mjData*", 1),  # NULL: the plant's
    ]),
    "tm_inputs": ("inp", [
        ("k0", "int", 1),  # the window's first step; each array below is (window, 3) from it
        ("times", "const double*", 1), ("q_des", "const double*", 1), ("qd_des", "const double*", 1),
        ("qdd_des", "const double*", 1), ("dist_b", "const double*", 1), ("dist_a", "const double*", 1),  # NULL: none
        ("noise", "const double*", 1),  # NULL: no sensor noise
        ("rows", "double*", 1),  # single runs: the window's trace rows (window, TM_NCOL)
        ("kept", "double*", 1),  # batched runs: (ceil(steps / trace_every), 8) decimated rows, or NULL
    ]),
    "tm_state": ("st", [
        ("k", "int", 1), ("started", "int", 1), ("det0_set", "int", 1), ("filt_set", "int", 1),
        ("alive", "int", 1), ("det0", "double", 1), ("F_filt", "double", 3), ("F_dot_filt", "double", 3),
    ]),
    "tm_results": ("res", [
        ("done", "int", 1), ("code", "int", 1), ("saturated", "int", 1), ("last_f", "int", 1),
        ("last_p", "int", 1), ("warned", "int", len(BAD_WARNINGS)), ("warn_info", "int", len(BAD_WARNINGS)),
        ("value", "double", 1), ("max_f", "double", 1), ("max_track", "double", 1), ("max_joint", "double", 1),
        ("final_f", "double", 1), ("final_track", "double", 1), ("max_level", "double", 1), ("tail_max", "double", 1),
    ]),
}
# C type -> (ctypes type, kind code that loop.c's tm_field reports via _Generic)
KINDS = {
    "int": (ctypes.c_int, 1), "double": (ctypes.c_double, 2), "const double*": (ctypes.POINTER(ctypes.c_double), 3),
    "double*": (ctypes.POINTER(ctypes.c_double), 4), "const mjModel*": (ctypes.c_void_p, 5),
    "mjData*": (ctypes.c_void_p, 6),
}


def _struct(name: str, fields) -> type[ctypes.Structure]:
    return type(name, (ctypes.Structure,), {"_fields_": [
        (f, KINDS[t][0] * n if n > 1 else KINDS[t][0]) for f, t, n in fields]})


_PART_TYPES = {name: _struct(name, fields) for name, (_, fields) in PARTS.items()}
Run = type("tm_run", (ctypes.Structure,), {"_fields_": [(member, _PART_TYPES[name]) for name, (member, _) in
                                                          PARTS.items()]})


def fields() -> list[tuple[str, int, int, int]]:
    """(part.field, offset, size, kind) of every field, as ctypes lays ``tm_run`` out."""
    out = []
    for name, (member, decl) in PARTS.items():
        base, part = getattr(Run, member).offset, _PART_TYPES[name]
        for f, t, _ in decl:
            out.append((f"{member}.{f}", base + getattr(part, f).offset, getattr(part, f).size, KINDS[t][1]))
    return out


def header() -> str:
    """The text of ``run.h``."""
    lines = ["/* Generated from twoarm_mj/loop/native/layout.py at build time: do not edit. */",
             "#ifndef TM_RUN_H", "#define TM_RUN_H", "#include <stddef.h>", "#include <mujoco/mujoco.h>", "",
             "/* divergence codes (twoarm_mj/loop/divergence.py) */",
             "enum { " + ", ".join(f"TM_{c.name} = {c.value}" for c in Code) + " };",
             "/* MuJoCo's warnings that stop a run, in BAD_WARNINGS order */",
             f"#define TM_NWARN {len(BAD_WARNINGS)}",
             "static const int TM_WARNINGS[TM_NWARN] = {" + ", ".join(w.name for w in BAD_WARNINGS) + "};",
             "/* follower laws (twoarm_mj/laws/direct_force.py) */",
             "enum { " + ", ".join(f"TM_{n.upper()} = {i}" for i, n in enumerate(FEEDFORWARDS)) + " };",
             "/* trace columns (twoarm_mj/loop/trace.py): each group's first column */",
             f"#define TM_NCOL {len(COLUMNS)}",
             "enum { " + ", ".join(f"TM_COL_{g.upper()} = {s.start}" for g, s in col.items()) + " };", ""]
    for name, (_, decl) in PARTS.items():
        lines.append("typedef struct {")
        for kind, group in itertools.groupby(decl, key=lambda field: field[1]):  # runs of one type per line
            names = [f"{f}[{n}]" if n > 1 else f for f, _, n in group]
            per_line = 1 if kind.endswith("*") else 8  # `T* a, b` would not make b a pointer
            lines += [f"  {kind} {', '.join(names[i:i + per_line])};" for i in range(0, len(names), per_line)]
        lines.append(f"}} {name};")
    lines += ["typedef struct {"] + [f"  {name} {member};" for name, (member, _) in PARTS.items()] + ["} tm_run;", ""]
    lines += ["/* every field's offset, size and type, for the loader's check (tm_field in loop.c) */",
              "#define TM_KIND(x) _Generic((x), int: 1, double: 2, const double*: 3, double*: 4, "
              "const mjModel*: 5, mjData*: 6, default: 0)",
              "#define TM_FIELD(part, f, e) {#part \".\" #f, offsetof(tm_run, part.f), "
              "sizeof(((tm_run*)0)->part.f), TM_KIND(((tm_run*)0)->part.f e)}",
              "static const struct { const char* name; size_t offset, size; int kind; } TM_FIELDS[] = {"]
    entries = [f"TM_FIELD({member}, {f}, {'[0]' if n > 1 else ''})," for member, decl in
               ((m, d) for m, d in PARTS.values()) for f, _, n in decl]
    lines += ["  " + " ".join(entries[i:i + 3]) for i in range(0, len(entries), 3)]
    lines += ["};", "#endif", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(header(), end="")
