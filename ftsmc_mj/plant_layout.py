"""The one declaration of the two flat parameter layouts the plant shares with compiled code.

* ``USERDATA``: MuJoCo's ``mjData.userdata`` (doubles) as read by the C callback
  ``_native/passive.c`` and written by ``plant.Plant``. The C header ``ftsmc_layout.h`` the
  callback includes is generated from this table by :func:`c_header` when the library is
  built (``native.library``), so C and Python cannot disagree about an offset.
* ``PACKED``: the plant's packed parameter vector ``Plant.P`` read by the numba kernels
  (``plant.plant_pre_step`` …). ``plant.py`` takes its ``P_*`` constants from it.

Both stay flat float64 arrays (not record dtypes): the batched engines stack many plants' ``P``
into one 2-D array and MuJoCo owns ``userdata``. Each table lists (name, length) in order; the
offsets are the running sums. Add a field by appending a row.
"""

from __future__ import annotations

from collections.abc import Sequence

from .rows import THR_MAX
from .rows import Layout as _RowsLayout

__all__ = ["Layout", "USERDATA", "PACKED", "FT_MAGIC", "c_header"]


class Layout(_RowsLayout):
    """``rows.Layout`` (the package's one packed-vector declaration) with a name, offsets by
    ``layout[name]`` and ``layout.slice(name)``."""

    def __init__(self, name: str, fields: Sequence[tuple[str, int]]) -> None:
        fields = tuple((str(n), int(k)) for n, k in fields)
        names = [n for n, _ in fields]
        if len(set(names)) != len(names) or any(k < 1 for _, k in fields):
            raise ValueError(f"{name}: duplicate or empty field in {fields}")
        super().__init__(*fields)
        self.name = name
        self.fields = fields
        self.length = dict(fields)

    def __getitem__(self, name: str) -> int:
        return self.offset[name]

    def slice(self, name: str) -> slice:
        o = self.offset[name]
        return slice(o, o + self.length[name])


FT_MAGIC = 314159.0  # userdata[magic]: the callback acts only on ftsmc-mj data

#: mjData.userdata, read by _native/passive.c at every RK4 stage.
USERDATA = Layout("userdata", (
    ("magic", 1),       # FT_MAGIC
    ("model", 1),       # 0 design, 1 paper, 2 physical (hydro.MODEL_ID)
    ("cur_speed", 1),   # current speed V_c (m/s)
    ("cur_dir", 1),     # current direction, towards, NED (rad)
    ("K", 9),           # K = M_RB M⁻¹, row major
    ("M", 9),           # total inertia M, row major
    ("D", 9),           # linear damping D, row major
    ("mass", 1),        # rigid-body mass m (kg)
    ("enabled", 1),     # 1 = callback acts, 0 = MuJoCo alone (benchmarks)
    ("wind", 3),        # environment force held over the period (body frame; N, N, N·m)
    ("cur_cb", 1),      # design/paper: 1 = current load D ν_c in the callback, 0 = in xfrc
))

#: Plant.P, read by the numba kernels of plant.py.
PACKED = Layout("P", (
    ("model", 1), ("M", 9), ("Minv", 9), ("D", 9), ("lo", 3), ("hi", 3),
    ("wind_on", 1), ("wind_v", 1), ("wind_dir", 1), ("gust_on", 1), ("gust_sig", 1),
    ("gust_t", 1), ("af", 1), ("al", 1), ("len", 1), ("cdt", 1), ("cdlb", 1), ("cdls", 1),
    ("delta", 1), ("sl", 1), ("rho", 1), ("cur_v", 1), ("cur_dir", 1), ("h", 1),
    # environment through xfrc_applied (1) or all in the callback (0); the hull's body id
    ("env_xfrc", 1), ("hull", 1), ("K", 9),
    # thrusters: count (0 = the generalised motors), B⁺ (n × 3, row major), the columns of B
    # (b_i at 3 i), and each thruster's [f_min, f_max] (N); THR_MAX = actuators.THR_MAX
    ("n_thr", 1), ("Bpinv", 3 * THR_MAX), ("bcol", 3 * THR_MAX), ("thr_lo", THR_MAX),
    ("thr_hi", THR_MAX),
))


def c_header() -> str:
    """``ftsmc_layout.h``: one ``#define FT_U_<NAME> offset`` per userdata field."""
    lines = ["/* Generated from ftsmc_mj/plant_layout.py (USERDATA) by native.py: do not edit. */",
             "#ifndef FTSMC_LAYOUT_H", "#define FTSMC_LAYOUT_H",
             f"#define FT_MAGIC {FT_MAGIC!r}", f"#define FT_NUSER {USERDATA.size}"]
    for n, k in USERDATA.fields:
        lines.append(f"#define FT_U_{n.upper()} {USERDATA.offset[n]}  /* {k} double(s) */")
    lines.append("#endif")
    return "\n".join(lines) + "\n"
